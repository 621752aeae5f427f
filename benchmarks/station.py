"""Simulated seconds per wall-clock second of the station with and without the camera
rendering at 30 Hz, and milliseconds per rendered frame. One core.
Writes out/benchmarks/station.json.

Usage: python -m benchmarks.station [--seconds 3]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from pegbot.models import load_robot_params
from pegbot.models.scenario import Scenario, TargetPlacement
from pegbot.robot_io import ports
from pegbot.robot_io.stations.simulated import build_sim_station, make_simulator

from benchmarks._common import pin_one_core, report


def run(params, scenario, camera: bool, seconds: float) -> float:
    station = build_sim_station(params, scenario, camera=camera)
    sim, ctx = make_simulator(station)
    station.port(ports.BASE_VELOCITY).FixValue(ctx, [0.1])
    q = params.home_q.copy()
    t0 = time.perf_counter()
    t = 0.0
    while t < seconds:  # a moving arm, commanded at 50 Hz, and the camera read at 30 Hz
        t += 1.0 / 50.0
        q[3] = params.home_q[3] + 0.1 * np.sin(2 * np.pi * 0.5 * t)
        station.port(ports.SERVO_COMMAND).FixValue(ctx, q)
        sim.AdvanceTo(t)
        if camera and int(t * 30) != int((t - 0.02) * 30):
            station.port(ports.COLOR_IMAGE).Eval(ctx)
            station.port(ports.DEPTH_IMAGE).Eval(ctx)
    return time.perf_counter() - t0


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="simulated time per run (s)")
    ap.add_argument("--out", type=Path, help="JSON output path")
    args = ap.parse_args(argv)
    pin_one_core()
    params = load_robot_params()
    scenario = Scenario(target=TargetPlacement(x=0.2))
    rows = []
    walls = {}
    for camera in (False, True):
        wall = run(params, scenario, camera, args.seconds)
        walls[camera] = wall
        rows.append(
            {
                "station": "with camera at 30 Hz" if camera else "without camera",
                "sim_s": args.seconds,
                "wall_s": wall,
                "realtime_factor": args.seconds / wall,
            }
        )
    frames = args.seconds * 30
    extra = {
        "ms_per_rendered_frame": (walls[True] - walls[False]) / frames * 1e3,
        "faster_than_real_time_with_camera": args.seconds / walls[True] > 1.0,
    }
    report("station", rows, extra, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
