"""`pegbot demo`: the most complete run the toolkit can do, with its outputs under out/demo."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from models import load_robot_params
from pegbot.preview import write_plan_preview
from planning.plan_io import plot_plan
from planning.verified import VerifiedPlanner

# A hole on the car's right, 0.25 m from the yaw axis, 0.05 m above the base frame.
DEMO_HOLE_B = np.array([0.0, -0.25, 0.05])
DEMO_AXIS_B = np.array([0.0, -1.0, 0.0])


def run_demo(out_dir: Path, params_file: str | None = None) -> dict:
    """Plan, verify and preview an insertion into the demo hole; write report.json (SI units),
    plan.png and preview.html under `out_dir`."""
    t0 = time.perf_counter()
    params = load_robot_params(params_file)
    planner = VerifiedPlanner(params)
    vp = planner.plan(DEMO_HOLE_B, DEMO_AXIS_B)
    data = planner.to_json(vp)
    out_dir.mkdir(parents=True, exist_ok=True)
    plot_plan(data, out_dir / "plan.png", params.joint_names)
    write_plan_preview(params, vp.plan, out_dir / "preview.html")
    report = {
        "what": "an insertion planned, verified and previewed (the mission itself is not built yet)",
        "hole_B_m": DEMO_HOLE_B.tolist(),
        "axis_B": DEMO_AXIS_B.tolist(),
        "feasible": data["feasible"],
        "duration_s": data["duration_s"],
        "phases": data["phases"],
        "peak_ratio": data["peak_ratio"],
        "insertion_deviation_m": data["insertion_deviation_m"],
        "quantisation_error_m": data["quantisation_error_m"],
        "clearance_m": data["clearance_m"],
        "wall_time_s": time.perf_counter() - t0,
        "files": ["report.json", "plan.png", "preview.html"],
    }
    (out_dir / "report.json").write_text(json.dumps(report, indent=2))
    return report


def print_summary(report: dict, out_dir: Path) -> None:
    print(f"pegbot demo: {report['what']}")
    print(
        f"  hole at {report['hole_B_m']} m in B: plan of {report['duration_s']:.2f} s, "
        f"verified {'ok' if report['feasible'] else 'FAILED'}; deviation from the axis "
        f"{report['insertion_deviation_m'] * 1000:.1e} mm, servo quantisation "
        f"{report['quantisation_error_m'] * 1000:.2f} mm (clearance {report['clearance_m'] * 1000:.1f} mm)"
    )
    print("  wrote " + ", ".join(str(out_dir / f) for f in report["files"]))
