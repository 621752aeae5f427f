"""The evaluation's episodes as Ray tasks, on a local cluster or the one at an address."""

from __future__ import annotations

import os

from pegbot.evaluation.episodes import EvalSpec, run_episode
from pegbot.evaluation.pool import WORKER_THREADS_ENV, episodes_per_process, progress_bar


def run_ray(spec: EvalSpec, address: str | None, workers: int, progress: bool = True) -> list[dict]:
    """Episodes as Ray tasks on the cluster at `address` (a local one when None)."""
    try:
        import ray
    except ImportError:
        raise RuntimeError("--ray needs the optional extra: pip install 'pegbot[ray]'") from None
    kwargs = {"include_dashboard": False, "log_to_driver": False, "ignore_reinit_error": True}
    if address:
        ray.init(address=address, **kwargs)
    else:
        ray.init(num_cpus=workers, **kwargs)
    try:
        env = {k: os.environ.get(k, v) for k, v in WORKER_THREADS_ENV.items()}
        per_process = episodes_per_process(spec)
        max_calls = 0 if per_process >= spec.episodes else per_process  # 0: a worker runs on
        task = ray.remote(max_calls=max_calls, runtime_env={"env_vars": env})(
            run_episode
        )  # workers with one thread each, as run_pool
        pending = [task.remote(spec, i) for i in range(spec.episodes)]
        results = []
        with progress_bar(len(pending), progress) as bar:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                results.extend(ray.get(done))
                bar.update(len(done))
    finally:
        ray.shutdown()
    return sorted(results, key=lambda r: r["episode"])
