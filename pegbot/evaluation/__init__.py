"""Monte-Carlo evaluation: many randomized simulated missions, in parallel on a process
pool or as Ray tasks. Episode i of seed S is always the same scenario. Units: m, rad, s.
`episodes` draws and runs one, `pool` and `cluster` run many, `summary` and `plots` report."""

from __future__ import annotations

import time

from pegbot.evaluation.cluster import run_ray
from pegbot.evaluation.episodes import EvalSpec, draw_scenario, run_episode
from pegbot.evaluation.plots import write_plots
from pegbot.evaluation.pool import run_pool
from pegbot.evaluation.summary import failure_kind, summarize, wilson_interval


def evaluate(
    spec: EvalSpec, workers: int = 2, ray_address: str | None | bool = False, progress: bool = True
) -> dict:
    """Run every episode; `ray_address` False: process pool; None or '': local Ray cluster."""
    from pegbot.robot_io.sim.render import renderer

    t0 = time.perf_counter()
    renderer()  # the render engine chosen (GL probed) once, here: the pool's workers inherit it
    if ray_address is False:
        results = run_pool(spec, workers, progress)
    else:
        results = run_ray(spec, ray_address or None, workers, progress)
    return summarize(spec, results, time.perf_counter() - t0)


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
