"""The whole mission in simulation: search, align, measure, plan, insert, retract.

Runs a scenario (TOML, or the default) and prints the verdict, the hole estimate error
and the insertion error (m), with the run log as JSON lines. Units: m, rad, s.

    python examples/mission_sim.py [--scenario FILE] [--seed N] [--log RUN.jsonl]
"""

from __future__ import annotations

import argparse
import sys

from pegbot.models import ModelError, load_robot_params
from pegbot.models.scenario import load_scenario
from pegbot.runs.sim_run import run_sim_mission


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", help="scenario TOML (m, rad)")
    ap.add_argument("--seed", type=int, help="noise seed (integer)")
    ap.add_argument("--log", help="run log path (JSON lines)")
    args = ap.parse_args(argv)
    try:
        scenario = load_scenario(args.scenario)
    except ModelError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if args.seed is not None:
        scenario = scenario.with_changes(seed=args.seed)
    report = run_sim_mission(load_robot_params(), scenario, log_path=args.log)
    print(f"success: {report.success}" + ("" if report.success else f" ({report.reason})"))
    for ph in report.phases:
        print(f"  {ph['name']:8s} {ph['t_start']:6.2f} -> {ph['t_end']:6.2f} s")
    if report.hole_estimate_error_m is not None:
        print(f"hole estimate error: {report.hole_estimate_error_m * 1000:.2f} mm")
    if report.insertion_error_m is not None:
        print(f"insertion lateral error: {report.insertion_error_m * 1000:.2f} mm")
    print(f"{report.sim_time_s:.1f} s simulated in {report.wall_time_s:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
