"""The mission in plain simulation and through the firmware in the loop (`pegbot sim
--firmware`: the real host code and pegbot-fw under simavr), on the same seeded scenarios:
success, the hole's estimate, simulated seconds per wall-clock second, and their ratio (the
goal: the firmware in the loop at least half as fast as the plain simulation). One core.
Writes out/benchmarks/firmware.json.

Usage: python -m benchmarks.firmware [--scenarios 4] [--seed 2026]
"""

from __future__ import annotations

import argparse
import statistics
import sys

import numpy as np

from benchmarks._common import pin_one_core, report
from pegbot.models import load_robot_params
from pegbot.models.scenario import Scenario, TargetPlacement
from pegbot.runs.sim_run import run_firmware_mission, run_sim_mission


def scenarios(n: int, seed: int):
    """The test suite's seeded placements (tests/pegbot/mission/test_mission.py)."""
    rng = np.random.default_rng(seed)
    for i in range(n):
        yield Scenario(
            seed=i,
            target=TargetPlacement(
                x=rng.uniform(0.3, 2.0),
                lateral=rng.uniform(0.22, 0.28),
                height=rng.uniform(0.12, 0.23),
                yaw=rng.uniform(-0.17, 0.17),
            ),
        )


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", type=int, default=4, help="seeded scenarios run both ways (count)")
    ap.add_argument("--seed", type=int, default=2026, help="seed of the placements (integer)")
    args = ap.parse_args(argv)
    if args.scenarios < 1:
        ap.error("--scenarios must be at least 1")
    pin_one_core()
    params = load_robot_params()
    rows = []
    for k, sc in enumerate(scenarios(args.scenarios, args.seed)):
        for mode, run in (("plain", run_sim_mission), ("firmware", run_firmware_mission)):
            r = run(params, sc)
            hole = r.hole_estimate_error_m
            rows.append(
                {
                    "scenario": k,
                    "mode": mode,
                    "success": r.success,
                    "reason": r.reason or "",
                    "hole_estimate_mm": None if hole is None else 1e3 * hole,
                    "sim_s": r.sim_time_s,
                    "wall_s": r.wall_time_s,
                    "realtime": r.sim_time_s / r.wall_time_s,
                    "serial_lines": (r.serial or {}).get("lines", 0),
                    "retries": (r.serial or {}).get("retries", 0),
                }
            )
    modes = ("plain", "firmware")
    rate = {m: statistics.median(x["realtime"] for x in rows if x["mode"] == m) for m in modes}
    extra = {
        "plain_successes": sum(x["success"] for x in rows if x["mode"] == "plain"),
        "firmware_successes": sum(x["success"] for x in rows if x["mode"] == "firmware"),
        "plain_realtime_median": rate["plain"],
        "firmware_realtime_median": rate["firmware"],
        "firmware_over_plain_speed": rate["firmware"] / rate["plain"],
    }
    report("firmware", rows, extra)
    return 0


if __name__ == "__main__":
    sys.exit(main())
