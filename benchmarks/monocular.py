"""The hole's pose without depth (`perception.monocular`) against the depth-based estimate
(`perception.geometry.estimate_hole`), both against the simulator's truth, on the tracked
robot's own frames at the measure pose.

Each placement of the task's range (face 0.22-0.28 m from the path, hole 0.12-0.23 m above
the floor, turned +-0.17 rad; the car stopped where the hole's axis crosses the yaw axis,
the arm at its search pose, as the measure phase sees the board) is rendered once in the
default world (a classroom's lamps and clutter, the D435i's effects, the rings printed at
the page's fit); the detector finds the target with the peg left out, as the mission does.
The monocular estimate takes the rings' print as `pegbot calibrate print --target`
measures it (the scenario's scale). It reports the mouth's error (mm) and the axis's (rad).

Usage: python -m benchmarks.monocular [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from benchmarks._common import report
from benchmarks.tracking import placement
from pegbot.mission.sighting import peg_region_of
from pegbot.models import load_robot_params
from pegbot.models.board import load_board
from pegbot.models.scenario import Scenario
from pegbot.perception.geometry import estimate_hole
from pegbot.perception.monocular import monocular_hole
from pegbot.perception.peg import peg_ignore_mask
from pegbot.perception.target import TargetDetector
from pegbot.planning.workspace import task_placements
from pegbot.robot_io.sim.simulated import SimulatedStation

GOAL_M = 0.001  # issue 43: the monocular estimate's median error at the measure pose


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, help="JSON output path")
    args = ap.parse_args(argv)
    params = load_robot_params()
    board, detector = load_board(), TargetDetector()
    intr = params.camera.intrinsics
    rows = []
    for k, (lat, h, yaw) in enumerate(task_placements()):
        scenario = Scenario(target=placement(lat, h, yaw), seed=k)
        station = SimulatedStation(params, scenario)
        station.wait(2.0 / params.camera.frame_rate_hz)
        frame = station.read_frame()
        X_CW = np.linalg.inv(station.world.X_WC_true(station.context))
        p_true = X_CW[:3, :3] @ scenario.p_WH() + X_CW[:3, 3]
        n_true = X_CW[:3, :3] @ scenario.X_WH()[:3, 2]
        ignore = peg_ignore_mask(frame.color, region=peg_region_of(params))
        det = detector.detect(frame.color, ignore)
        row = {"lateral_m": lat, "height_m": h, "yaw_rad": yaw, "found": det.found}
        if det.found:
            depth = estimate_hole(det.target, frame.depth_m, intr, ignore)
            mono = monocular_hole(det.target, intr, board.printed_at(scenario.printed.scale))
            for name, est in (("depth", depth), ("mono", mono)):
                if est is None:
                    continue
                row[f"{name}_mm"] = float(np.linalg.norm(est.p_C - p_true) * 1e3)
                row[f"{name}_axis_rad"] = float(np.arccos(np.clip(est.n_C @ n_true, -1.0, 1.0)))
            row["range_m"] = float(np.linalg.norm(p_true))
        station.close()
        rows.append(row)
    found = [r for r in rows if "mono_mm" in r and "depth_mm" in r]
    for r in rows:  # a placement where the target or an estimate was not found: NaN
        for key in ("depth_mm", "depth_axis_rad", "mono_mm", "mono_axis_rad", "range_m"):
            r.setdefault(key, float("nan"))
    extra = {"placements": len(rows), "compared": len(found), "goal_mm": GOAL_M * 1e3}
    for name in ("mono", "depth"):
        err = np.array([r[f"{name}_mm"] for r in found])
        ax = np.array([r[f"{name}_axis_rad"] for r in found])
        extra |= {
            f"{name}_median_mm": float(np.median(err)),
            f"{name}_p95_mm": float(np.percentile(err, 95)),
            f"{name}_max_mm": float(err.max()),
            f"{name}_axis_median_rad": float(np.median(ax)),
            f"{name}_axis_max_rad": float(ax.max()),
        }
    report("monocular", rows, extra, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
