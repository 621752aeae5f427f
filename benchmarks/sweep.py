"""A sweep's episode wall time split into its parts, in one process as a pool's worker runs
them: the station's build (the plant, the scene's meshes, the renderer's context) before
the mission's first log line, each mission phase, the judging and closing after it; the
first episode (which also pays the process's imports and first renders) apart from the
rest. The same draws as `pegbot eval --seed`. Writes out/benchmarks/sweep.json.

Usage: python -m benchmarks.sweep [--episodes 8] [--seed 5]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks._common import pin_one_core, report
from pegbot.evaluation.episodes import EvalSpec, draw_scenario, free_stations
from pegbot.models import load_robot_params
from pegbot.planning.planner import VerifiedPlanner
from pegbot.runs.sim_run import run_sim_mission


def episode_parts(log: Path, t_call: float, t_return: float) -> dict[str, float]:
    """Seconds of wall time of each part of one episode from its run log (`wall_time` of
    each event) and the instants (s, time.time()) of the call and its return."""
    events = [json.loads(line) for line in log.read_text().splitlines()]
    parts: dict[str, float] = {"station build": events[0]["wall_time"] - t_call}
    start = {}
    for e in events:
        if e["event"] == "phase_start":
            start[e["phase"]] = e["wall_time"]
        elif e["event"] == "phase_end" and e["phase"] in start:
            parts[e["phase"]] = parts.get(e["phase"], 0.0) + e["wall_time"] - start.pop(e["phase"])
    judged = next((e["wall_time"] for e in events if e["event"] == "judged"), events[-1]["wall_time"])
    parts["judge and close"] = t_return - judged
    parts["total"] = t_return - t_call
    parts["other (between phases)"] = parts["total"] - sum(v for k, v in parts.items() if k != "total")
    return parts


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--episodes", type=int, default=8, help="episodes, the first timed apart (count)")
    ap.add_argument("--seed", type=int, default=5, help="the sweep's seed (integer)")
    ap.add_argument("--out", type=Path, help="JSON output path")
    args = ap.parse_args(argv)
    pin_one_core()
    t0 = time.time()
    params = load_robot_params()
    planner = VerifiedPlanner(params)
    setup_s = time.time() - t0
    spec = EvalSpec(episodes=args.episodes, seed=args.seed)
    split = []
    with tempfile.TemporaryDirectory(prefix="pegbot-sweep-bench-") as tmp:
        for i in range(args.episodes):
            log = Path(tmp) / f"{i}.jsonl"
            t_call = time.time()
            r = run_sim_mission(
                params,
                draw_scenario(spec, i),
                log_path=log,
                planner=planner,
                config=spec.mission_config(),
                sweep=True,
            )
            free_stations()
            parts = episode_parts(log, t_call, time.time())
            parts["success"] = r.success
            split.append(parts)
    names = [k for k in split[0] if k != "success"]
    for p in split:
        names += [k for k in p if k not in names and k != "success"]
    rest = split[1:] or split
    rows = [
        {
            "part": name,
            "first_episode_s": split[0].get(name, 0.0),
            "later_median_s": float(np.median([p.get(name, 0.0) for p in rest])),
            "later_share": float(
                np.median([p.get(name, 0.0) for p in rest]) / np.median([p["total"] for p in rest])
            ),
        }
        for name in names
    ]
    extra = {
        "episodes": args.episodes,
        "successes": int(sum(p["success"] for p in split)),
        "process_setup_s": setup_s,
        "later_episode_median_s": float(np.median([p["total"] for p in rest])),
    }
    report("sweep", rows, extra, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
