"""The evaluation's episodes as Ray tasks, on a local cluster or the one at an address.

A local cluster (no address) runs on this machine's loopback only: every node and the
driver on 127.0.0.1 (`LOOPBACK_ENV`), nothing listening on the network interface. At an
address, a task whose node dies is retried on another (TASK_RETRIES) and every episode's
record comes back exactly once. A failed episode's files (its scenario, its recording) come
back inside its record and are written under the sweep's folder, on the driver's machine."""

from __future__ import annotations

import dataclasses
import os

from pegbot.evaluation.episodes import EvalSpec, run_episode, write_shipped
from pegbot.evaluation.pool import WORKER_THREADS_ENV, episodes_per_process, progress_bar

TASK_RETRIES = 3  # a task lost with its node runs again this many times at most
# Ray resolves 127.0.0.1 to the machine's network address unless it runs as a one-machine
# cluster; this keeps every node it starts, and the driver, on the loopback interface
LOOPBACK_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0"}
LOOPBACK = ("127.0.0.1", "localhost")


def on_loopback(address: str | None) -> bool:
    """Whether the cluster at `address` (None: a local one) is on this machine's loopback."""
    return address is None or address.rsplit(":", 1)[0] in LOOPBACK


def run_ray(
    spec: EvalSpec,
    address: str | None,
    workers: int,
    progress: bool = True,
    indices: list[int] | None = None,
    on_result=None,
) -> list[dict]:
    """Episodes `indices` (default all) as Ray tasks on the cluster at `address` (a local
    one on loopback when None), each record handed to `on_result` as it comes back."""
    loopback = on_loopback(address)
    if loopback:
        for k, v in LOOPBACK_ENV.items():
            os.environ.setdefault(k, v)
    try:
        import ray
    except ImportError:
        raise RuntimeError("--ray needs the optional extra: pip install 'pegbot[ray]'") from None
    kwargs = {"include_dashboard": False, "log_to_driver": False, "ignore_reinit_error": True}
    if loopback:
        kwargs["_node_ip_address"] = "127.0.0.1"
    if address:
        del kwargs["include_dashboard"]
        ray.init(address=address, **kwargs)
    else:  # "local": a new cluster of its own, never one already running on this machine
        ray.init(address="local", num_cpus=workers, **kwargs)
    todo = list(range(spec.episodes)) if indices is None else list(indices)
    if spec.out_dir is not None:  # a worker node's disk is not ours: its files come back in the records
        spec = dataclasses.replace(spec, ship_files=True)
    try:
        env = {k: os.environ.get(k, v) for k, v in WORKER_THREADS_ENV.items()}
        per_process = episodes_per_process(spec)
        max_calls = 0 if per_process >= spec.episodes else per_process  # 0: a worker runs on
        task = ray.remote(max_calls=max_calls, max_retries=TASK_RETRIES, runtime_env={"env_vars": env})(
            run_episode
        )  # workers with one thread each, as run_pool
        pending = [task.remote(spec, i) for i in todo]
        results = []
        with progress_bar(len(pending), progress) as bar:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                for r in ray.get(done):
                    if spec.out_dir is not None:
                        r = write_shipped(r, spec.out_dir)
                    results.append(r)
                    if on_result is not None:
                        on_result(r)
                bar.update(len(done))
    finally:
        ray.shutdown()
    return sorted(results, key=lambda r: r["episode"])
