"""Plan an insertion and save it as a self-contained Meshcat page (Drake's own Meshcat,
`StaticHtml()`): open the file in a browser to replay the arm, the car and the board.
Units: m, rad, s.

    python examples/preview_meshcat.py --hole 0 -0.25 0.05 --axis 0 -1 0 --out out/preview.html
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pegbot.models import load_robot_params
from pegbot.planning.exceptions import PlanningError
from pegbot.planning.planner import VerifiedPlanner
from pegbot.preview import write_plan_preview


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hole", nargs=3, type=float, default=[0.0, -0.25, 0.05], help="hole mouth in B (m)")
    ap.add_argument("--axis", nargs=3, type=float, default=[0.0, -1.0, 0.0], help="hole axis, into the hole")
    ap.add_argument("--out", type=Path, default=Path("out/preview.html"), help="HTML file to write")
    args = ap.parse_args(argv)
    params = load_robot_params()
    try:
        vp = VerifiedPlanner(params).plan(args.hole, args.axis)
    except PlanningError as e:
        print(f"infeasible: {e}", file=sys.stderr)
        return 3
    args.out.parent.mkdir(parents=True, exist_ok=True)
    path = write_plan_preview(params, vp.plan, args.out)
    size_kb = path.stat().st_size / 1024
    print(f"plan: {vp.plan.duration:.3f} s in {len(vp.plan.phases)} phases; wrote {path} ({size_kb:.0f} kB)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
