"""How far the executed insertion strays from the hole's axis on the simulated servos.

Each placement of the task's range (face 0.22-0.28 m from the path, hole 0.12-0.23 m above
the floor, turned +-0.17 rad; the car stopped where the hole's axis crosses the yaw axis)
gets a verified open-loop plan, whose servo frames are played on the simulated station
(no camera) at 50 Hz while the peg's tip is read every 2 ms. Inside the hole (the tip past
its mouth) it reports, across the axis (mm):

- settled: what the frames' counts leave once the servos settle on them (the plan's own
  prediction: quantisation, the sag lead, the play);
- executed: where the tip really went (settled error, the servos' dynamics, their play);
- drift: how far it moved from where it entered (what a visual servo that aimed the peg
  at the mouth still suffers);
- jolt: the largest stray within one frame beyond the larger of where it started and where
  it ended (a count's step overshooting, before the servos settle);
- beyond foreseen: executed less the verified plan's foreseen path stray (ServoFrames.q_path,
  planning.servo_response), what the margin (robot.toml servo.step_jolt_m) is kept for.

The servos have robot.toml's play (what the host's model assumes), then `--play` (a worn
servo's, which the model does not know).

Usage: python -m benchmarks.tracking [--play RAD] [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmarks._common import report
from pegbot.models import load_robot_params
from pegbot.models.scenario import Flaws, Scenario, TargetPlacement
from pegbot.planning.exceptions import PlanningError
from pegbot.planning.planner import VerifiedPlanner
from pegbot.planning.workspace import task_placements
from pegbot.robot_io.sim import ports
from pegbot.robot_io.sim.simulated import build_sim_diagram, make_simulator

STEP_S = 0.002  # the tip is read this often (s)


def placement(lateral: float, height: float, yaw: float) -> TargetPlacement:
    """The board `lateral` m from the path, the car stopped where its axis crosses the yaw axis."""
    return TargetPlacement(x=lateral * np.tan(yaw), lateral=lateral, height=height, yaw=yaw)


def play_plan(params, planner: VerifiedPlanner, target: TargetPlacement, play_rad: float) -> dict | None:
    """One placement: the plan played on the simulated servos, its strays (m); None when
    no plan reaches it."""
    flaws = replace(Flaws.ideal(), servo_backlash_rad=play_rad)  # the servos' play alone
    scenario = Scenario(target=target, flaws=flaws)
    station = build_sim_diagram(params, scenario, camera=False)
    simulator, context = make_simulator(station)
    X_BH = np.linalg.inv(station.X_WB(context)) @ scenario.X_WH()
    try:
        vp = planner.plan(X_BH[:3, 3], X_BH[:3, 2])
    except PlanningError:  # out of reach or infeasible: not a tracking figure
        return None
    frames = vp.frames
    X_HW = np.linalg.inv(scenario.X_WH())
    port = station.port(ports.SERVO_COUNTS)
    tips, frame_of = [], []
    for k, t in enumerate(frames.t):
        port.FixValue(context, frames.counts[k])
        t_next = frames.t[k + 1] if k + 1 < len(frames.t) else t + 0.3
        while context.get_time() < t_next - 1e-9:
            simulator.AdvanceTo(context.get_time() + STEP_S)
            tips.append((X_HW @ np.append(station.X_WE_true(context)[:3, 3], 1.0))[:3])
            frame_of.append(k)
    tips, frame_of = np.array(tips), np.array(frame_of)
    inside = tips[:, 2] > 0.0
    if not inside.any():
        return {"entered": False}
    across = tips[:, :2]
    entry = across[np.argmax(inside)]
    jolt = 0.0
    stray = np.linalg.norm(across, axis=1)
    for k in np.unique(frame_of[inside]):
        rows = np.flatnonzero(frame_of == k)
        start = stray[rows[0] - 1] if rows[0] > 0 else stray[rows[0]]
        m = inside[rows]
        jolt = max(jolt, float(stray[rows][m].max() - max(start, stray[rows[-1]])))
    q_settled = frames.q_settled
    kin = planner.quantizer.kin
    X_HB = np.linalg.inv(X_BH)
    settled_H = (kin.tool_point(q_settled) @ X_HB[:3, :3].T) + X_HB[:3, 3]
    planned_H = (kin.tool_point(frames.q_planned) @ X_HB[:3, :3].T) + X_HB[:3, 3]
    in_frames = planned_H[:, 2] > 0.0
    settled = np.linalg.norm(settled_H[in_frames, :2], axis=1).max() if in_frames.any() else 0.0
    return {
        "entered": True,
        "settled_m": float(settled),
        "executed_m": float(np.linalg.norm(across[inside], axis=1).max()),
        "drift_m": float(np.linalg.norm(across[inside] - entry, axis=1).max()),
        "jolt_m": jolt,
        "beyond_foreseen_m": float(np.linalg.norm(across[inside], axis=1).max())
        - (vp.execution.path_stray_m or 0.0),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--play",
        type=float,
        default=0.0087,
        help="the servos' horn play in the second run (rad; the first: robot.toml's)",
    )
    ap.add_argument("--out", type=Path, help="JSON output path")
    args = ap.parse_args(argv)
    params = load_robot_params()
    planner = VerifiedPlanner(params)
    clearance = planner.clearance_m
    rows, per = [], {}
    for play in (params.servo.play_rad, args.play):
        results = []
        for lat, h, yaw in task_placements():
            r = play_plan(params, planner, placement(lat, h, yaw), play)
            if r is not None:
                results.append({"lateral_m": lat, "height_m": h, "yaw_rad": yaw, **r})
        entered = [r for r in results if r["entered"]]
        per[f"play_{play:g}"] = results

        def stat(key, rs=entered):
            v = np.array([r[key] for r in rs]) * 1e3
            return float(np.median(v)), float(v.max())

        row = {"play_rad": play, "placements": len(results), "entered": len(entered)}
        for key in ("settled_m", "executed_m", "drift_m", "jolt_m", "beyond_foreseen_m"):
            med, top = stat(key)
            row[f"{key[:-2]}_median_mm"], row[f"{key[:-2]}_max_mm"] = med, top
        row["beyond_clearance"] = sum(r["executed_m"] > clearance for r in entered)
        rows.append(row)
    report("tracking", rows, {"clearance_m": clearance, "placements": per}, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
