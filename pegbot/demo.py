"""`pegbot demo`: the most complete run the toolkit can do, with its outputs under out/demo."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from models import load_robot_params
from planning.kinematics import ArmKinematics

# A hole on the car's right, 0.25 m from the yaw axis, 0.05 m above the base frame.
DEMO_HOLE_B = np.array([0.0, -0.25, 0.05])


def run_demo(out_dir: Path, params_file: str | None = None) -> dict:
    """Solve the kinematics of the demo hole and write `report.json` (m, rad)."""
    t0 = time.perf_counter()
    params = load_robot_params(params_file)
    kin = ArmKinematics.from_params(params)
    res = kin.ik_free_pitch(DEMO_HOLE_B)
    X_BE = kin.fk(res.q)
    report = {
        "what": "kinematics of the demo hole (the mission is not built yet)",
        "hole_B_m": DEMO_HOLE_B.tolist(),
        "q_rad": res.q.tolist(),
        "branch": res.branch,
        "phi_rad": res.phi,
        "fk_error_m": float(np.linalg.norm(X_BE[:3, 3] - DEMO_HOLE_B)),
        "solutions": [
            {"q": s.q.tolist(), "within_limits": s.within_limits, "branch": s.branch} for s in res.solutions
        ],
        "wall_time_s": time.perf_counter() - t0,
    }
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "report.json").write_text(json.dumps(report, indent=2))
    return report


def print_summary(report: dict, out_dir: Path) -> None:
    q = ", ".join(f"{v:+.4f}" for v in report["q_rad"])
    print(f"pegbot demo: {report['what']}")
    print(f"  hole at {report['hole_B_m']} m in B -> q = [{q}] rad ({report['branch']})")
    print(f"  FK of that q misses the hole by {report['fk_error_m'] * 1000:.2e} mm")
    print(f"  wrote {out_dir / 'report.json'}")
