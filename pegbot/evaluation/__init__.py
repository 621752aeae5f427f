"""Monte-Carlo evaluation: many randomized simulated missions, in parallel on a process
pool or as Ray tasks. Episode i of seed S is always the same scenario. Units: m, rad, s.
`episodes` draws and runs one, `pool` and `cluster` run many, `summary` and `plots` report."""

from __future__ import annotations

import time

from pegbot.evaluation.cluster import run_ray
from pegbot.evaluation.episodes import EvalSpec, draw_scenario, run_episode
from pegbot.evaluation.journal import Journal
from pegbot.evaluation.plots import write_plots
from pegbot.evaluation.pool import run_pool
from pegbot.evaluation.summary import failure_kind, summarize, wilson_interval


def evaluate(
    spec: EvalSpec,
    workers: int = 2,
    ray_address: str | None | bool = False,
    progress: bool = True,
    resume: bool = False,
) -> dict:
    """Run every episode; `ray_address` False: process pool; None or '': local Ray cluster.
    With `spec.out_dir`, every finished episode goes to its journal at once
    (out_dir/episodes.jsonl) and, with `resume`, the episodes already there are not run
    again (the summary counts them)."""
    from pegbot.robot_io.sim.render import renderer

    t0 = time.perf_counter()
    journal = None if spec.out_dir is None else Journal(spec.out_dir)
    done = journal.finished(spec) if journal is not None and resume else []
    finished = {r["episode"] for r in done}
    todo = [i for i in range(spec.episodes) if i not in finished]
    on_result = None
    if journal is not None:
        journal.start(spec)
        on_result = journal.append
    try:
        if not todo:
            results = []
        elif ray_address is False:
            renderer()  # the render engine chosen (GL probed) once, here: the pool's workers inherit it
            results = run_pool(spec, workers, progress, indices=todo, on_result=on_result)
        else:
            results = run_ray(spec, ray_address or None, workers, progress, indices=todo, on_result=on_result)
    except KeyboardInterrupt:
        if journal is not None:
            from pegbot.interrupts import kept

            journal.close()
            finished = {r["episode"] for r in journal.finished(spec)}
            drop_unfinished(spec, finished)
            kept(
                "the sweep's journal",
                journal.path,
                f"{len(finished)} of {spec.episodes} episodes; "
                f"pegbot eval --resume {spec.out_dir} runs the rest",
            )
        raise
    finally:
        if journal is not None:
            journal.close()
    everything = sorted(done + results, key=lambda r: r["episode"])
    summary = summarize(spec, everything, time.perf_counter() - t0)
    summary["resumed_episodes"] = len(done)
    return summary


def drop_unfinished(spec: EvalSpec, finished: set[int]) -> None:
    """Remove the files of every episode the journal does not hold (an interrupted sweep's
    episodes under way: their recordings end mid-run, and a resume runs them again)."""
    import shutil
    from pathlib import Path

    root = Path(spec.out_dir) / "episodes"
    if not root.is_dir():
        return
    for folder in root.iterdir():
        if folder.is_dir() and not (folder.name.isdigit() and int(folder.name) in finished):
            shutil.rmtree(folder, ignore_errors=True)


__all__ = [
    "EvalSpec",
    "draw_scenario",
    "evaluate",
    "failure_kind",
    "run_episode",
    "summarize",
    "wilson_interval",
    "write_plots",
]
