"""Plan an insertion, verify it independently and plot it against its limits.

Writes PLOT (q, qd, tau against the servo limits, phases shaded) and, with --workspace,
a map of the reachable band. Units: m, rad, s.

    python examples/plan_and_verify.py --hole 0 -0.25 0.05 --axis 0 -1 0 --out out/example
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from pegbot.models import load_robot_params
from pegbot.planning.exceptions import PlanningError
from pegbot.planning.plan_io import plot_plan
from pegbot.planning.planner import VerifiedPlanner
from pegbot.planning.workspace import plot_workspace


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hole", nargs=3, type=float, default=[0.0, -0.25, 0.05], help="hole mouth in B (m)")
    ap.add_argument("--axis", nargs=3, type=float, default=[0.0, -1.0, 0.0], help="hole axis, into the hole")
    ap.add_argument("--out", type=Path, default=Path("out/example"), help="output folder")
    ap.add_argument("--workspace", action="store_true", help="also plot the reachable band (takes ~20 s)")
    args = ap.parse_args(argv)
    params = load_robot_params()
    planner = VerifiedPlanner(params)
    try:
        vp = planner.plan(args.hole, args.axis)
    except PlanningError as e:
        print(f"infeasible: {e}", file=sys.stderr)
        return 3
    data = planner.to_json(vp)
    args.out.mkdir(parents=True, exist_ok=True)
    plot_plan(data, args.out / "plan.png", params.joint_names)
    (args.out / "plan.json").write_text(json.dumps(data))
    print(f"plan: {vp.plan.duration:.3f} s, verification {'passed' if vp.report.passed else 'FAILED'}")
    print(f"  peak/limit: {', '.join(f'{k} {v:.3f}' for k, v in vp.report.peak_ratio.items())}")
    print(
        f"  deviation from the axis {vp.report.insertion_deviation_m * 1e3:.2e} mm, "
        f"servo quantisation {vp.frames.insertion_error_m * 1e3:.3f} mm, "
        f"clearance {planner.clearance_m * 1e3:.1f} mm"
    )
    print(f"  wrote {args.out / 'plan.png'} and {args.out / 'plan.json'}")
    if args.workspace:
        shares = plot_workspace(planner.planner, args.out / "workspace.png")
        print(
            "  required box feasible: "
            + ", ".join(f"pitch {k:+.1f}: {v * 100:.0f}%" for k, v in shares.items())
        )
        print(f"  wrote {args.out / 'workspace.png'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
