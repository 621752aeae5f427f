"""Simulated seconds per wall-clock second of the station with and without the camera
rendering at 30 Hz, and milliseconds per rendered frame (colour and aligned depth), split
into the renderer's passes and the D435i's effects, for each render engine that works here
(OpenGL needs an X display; VTK is the reference), each in a process of its own. One core.
Beside them, the engine's own cost of a colour image at the camera's size (ms), with
nothing in view and with one lit box filling it: what any scene costs it per covered pixel.
Each engine in the default world (a classroom's lamps with shadows, the print's gloss,
clutter and a wall, the white balance) and in `Scenario.kind()` (the world the frame's
budget was set in), with the classroom's frame cost over the kind one's. Writes out/benchmarks/station.json.

Usage: python -m benchmarks.station [--seconds 3]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from benchmarks._common import pin_one_core, report
from pegbot.models import load_robot_params
from pegbot.models.scenario import Scenario, TargetPlacement
from pegbot.robot_io.sim import ports
from pegbot.robot_io.sim.simulated import build_sim_diagram, make_simulator

STAGES = ("render_color_ms", "render_depth_ms", "effects_color_ms", "effects_depth_ms")


def run(params, scenario, camera: bool, seconds: float) -> tuple[float, dict]:
    """Wall time (s) of `seconds` of simulated time, and with the camera, each frame's
    stages (ms): the renderer's colour and depth passes (the `camera` system's outputs),
    then the D435i's effects on each (the station's outputs, the renders cached)."""
    station = build_sim_diagram(params, scenario, camera=camera)
    sim, ctx = make_simulator(station)
    station.port(ports.BASE_VELOCITY).FixValue(ctx, [0.1])
    if camera:
        cam = station.diagram.GetSubsystemByName("camera")
        cam_ctx = cam.GetMyContextFromRoot(ctx)
        stages = dict(
            zip(
                STAGES,
                [
                    (cam.GetOutputPort("color"), cam_ctx),
                    (cam.GetOutputPort("depth"), cam_ctx),
                    (station.port(ports.COLOR_IMAGE), ctx),
                    (station.port(ports.DEPTH_IMAGE), ctx),
                ],
                strict=True,
            )
        )
    times = {k: [] for k in STAGES}
    q = params.home_q.copy()
    t0 = time.perf_counter()
    t = 0.0
    while t < seconds:  # a moving arm, commanded at 50 Hz, and the camera read at 30 Hz
        t += 1.0 / 50.0
        q[3] = params.home_q[3] + 0.1 * np.sin(2 * np.pi * 0.5 * t)
        station.port(ports.SERVO_COUNTS).FixValue(ctx, station.servos.codec.encode(q))
        sim.AdvanceTo(t)
        if camera and int(t * 30) != int((t - 0.02) * 30):
            for name, (port, context) in stages.items():
                t1 = time.perf_counter()
                port.Eval(context)
                times[name].append(time.perf_counter() - t1)
    return time.perf_counter() - t0, times


def colour_pass_bounds(params, frames: int = 40) -> tuple[float, float]:
    """The render engine's mean time (ms) for the camera's colour image of an empty view
    and of a view filled by one lit box, in the station's lights (the box nudged each frame
    so that every frame is rendered)."""
    from pegbot.robot_io.sim.render import BoxScene, renderer
    from pegbot.robot_io.sim.simulated import camera_info, camera_lights

    scene = BoxScene(renderer(), camera_info(params.camera.intrinsics), camera_lights(), (4.0, 4.0, 0.1))
    ms = []
    for z in (-1.0, 1.0):  # behind the camera, then in front of it, filling the view
        scene.color(z)  # the first frame sets the engine up
        total = 0.0
        for i in range(1, frames + 1):
            t0 = time.perf_counter()
            scene.color(z + 1e-4 * i)
            total += time.perf_counter() - t0
        ms.append(total / frames * 1e3)
    return ms[0], ms[1]


def measure(seconds: float, world: str) -> dict:
    """This process's engine in `world` ("kind" or "classroom"): wall time (s) of `seconds` of
    simulated time without and with the camera, the cost of a frame (ms) and its stages'
    (the mean over the frames: the view fills as the car drives to the board)."""
    from pegbot.robot_io.sim.render import renderer

    params = load_robot_params()
    target = TargetPlacement(x=0.2)
    scenario = Scenario.kind(target=target) if world == "kind" else Scenario(target=target)
    wall_without, _ = run(params, scenario, False, seconds)
    wall_with, times = run(params, scenario, True, seconds)
    empty_ms, filled_ms = colour_pass_bounds(params)
    return {
        "engine": renderer(),
        "world": world,
        "realtime_without_camera": seconds / wall_without,
        "realtime_with_camera": seconds / wall_with,
        "ms_per_frame": (wall_with - wall_without) / (seconds * 30) * 1e3,
        **{k: float(np.mean(v) * 1e3) for k, v in times.items()},
        "empty_view_color_ms": empty_ms,
        "filled_view_color_ms": filled_ms,
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="simulated time per run (s)")
    ap.add_argument("--out", type=Path, help="JSON output path")
    ap.add_argument("--engine", choices=("gl", "vtk"), help=argparse.SUPPRESS)  # a child's run
    ap.add_argument("--world", choices=("kind", "classroom"), default="kind", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    pin_one_core()
    if args.engine:
        print(json.dumps(measure(args.seconds, args.world)))
        return 0
    from pegbot.robot_io.sim.render import ENV, gl_works

    engines = ["vtk"] + (["gl"] if gl_works()[0] else [])
    rows = []
    for engine in engines:
        for world in ("kind", "classroom"):
            r = subprocess.run(
                [
                    sys.executable,
                    "-m",
                    "benchmarks.station",
                    "--engine",
                    engine,
                    "--world",
                    world,
                    "--seconds",
                    str(args.seconds),
                ],
                capture_output=True,
                text=True,
                env=dict(os.environ, **{ENV: engine}),
            )
            if r.returncode != 0:
                print(r.stderr, file=sys.stderr)
                return 1
            rows.append(json.loads(r.stdout.strip().splitlines()[-1]))
    kind = {row["engine"]: row["ms_per_frame"] for row in rows if row["world"] == "kind"}
    for row in rows:
        row["frame_vs_vtk"] = row["ms_per_frame"] / kind["vtk"]
        row["frame_vs_kind"] = row["ms_per_frame"] / kind[row["engine"]]
    best = min((row for row in rows if row["world"] == "kind"), key=lambda row: row["ms_per_frame"])
    extra = {
        "ms_per_frame_best": best["ms_per_frame"],
        "realtime_with_camera_best": best["realtime_with_camera"],
        "best_engine": best["engine"],
    }
    report("station", rows, extra, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
