"""The evaluation's episodes on a process pool: batches of episodes in fresh processes,
one thread per library in each, the workers ending with the sweep."""

from __future__ import annotations

import math
import os
import queue
import threading
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from multiprocessing import get_context

from pegbot.evaluation.episodes import EvalSpec, error_record, run_episode

PARENT_CHECK_S = 1.0


def exit_with_parent(parent_pid: int) -> None:
    """In a worker: end this process within PARENT_CHECK_S (s) of the sweep's process
    ending (killed), instead of running its batch on for nobody. A Ctrl-C or hangup, sent
    to the terminal's every process, is the sweep's to handle: the worker ignores it (the
    sweep then ends its workers)."""
    import signal

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGHUP, signal.SIG_IGN)

    def watch() -> None:
        while True:
            time.sleep(PARENT_CHECK_S)
            if os.getppid() != parent_pid:
                os._exit(1)

    threading.Thread(target=watch, daemon=True, name="exit-with-parent").start()


def progress_bar(total: int, enabled: bool):
    from tqdm import tqdm

    return tqdm(total=total, desc="episodes", unit="ep", disable=not enabled)


# pydrake 1.51 never frees a diagram that holds a Python LeafSystem (RobotLocomotion/drake
# #23161): every episode's station stays in its process. Closing it frees its camera's world
# and noise (some 60 MB); about 7 MB an episode still stays. So there no process runs more
# than this many stations (a fresh process costs some 3 s of imports and first calls). A
# Drake that frees them (`frees_python_systems`, measured) runs each worker's share in one.
EPISODES_PER_PROCESS = 50


def episodes_per_process(spec: EvalSpec) -> int:
    """Episodes one process runs: all of them where this Drake frees a dropped station,
    else EPISODES_PER_PROCESS stations' worth (an episode that calibrates builds two)."""
    from pegbot.models.drake_compat import frees_python_systems

    if frees_python_systems():
        return max(1, spec.episodes)
    return max(1, EPISODES_PER_PROCESS // (2 if spec.calibrate else 1))


def batches(episodes, workers: int, per_process: int) -> list[list[int]]:
    """Episode indices (`episodes`: a count, or the indices themselves) in consecutive
    batches of at most `per_process`, of one size, about a multiple of `workers` of them
    (so that the workers run out of work at about the same time), and one for each worker
    that can have one."""
    todo = list(range(episodes)) if isinstance(episodes, int) else list(episodes)
    n, workers = len(todo), max(workers, 1)
    count = workers * math.ceil(n / (workers * max(per_process, 1)))
    size = max(1, math.ceil(n / max(count, 1)))
    return [todo[i : i + size] for i in range(0, n, size)]


# What each worker of a pool starts with (unless set already): one thread for every library
# that would start its own, since the pool already keeps every core busy. Mesa's llvmpipe
# renders on LP_NUM_THREADS; OpenBLAS's threads, spinning beside another worker's, made
# the episodes 1.4 times slower (its small products: the plane fit, the dynamics).
WORKER_THREADS_ENV = {
    "LP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "OMP_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
}


@contextmanager
def worker_threads_env():
    """os.environ with WORKER_THREADS_ENV's defaults while the pool's processes start."""
    saved = {k: os.environ.get(k) for k in WORKER_THREADS_ENV}
    for k, v in WORKER_THREADS_ENV.items():
        os.environ.setdefault(k, v)
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def run_pool(
    spec: EvalSpec,
    workers: int,
    progress: bool = True,
    per_process: int | None = None,
    indices: list[int] | None = None,
    on_result=None,
) -> list[dict]:
    """The episodes `indices` (default all) on `workers` processes at a time, each record
    handed to `on_result` as it comes. Each batch of at most `per_process` episodes runs in
    a fresh process that ends with the batch (no worker recycling inside a pool, which
    deadlocked Python 3.11's executor once): a worker's memory is bounded by its batch
    (default `episodes_per_process(spec)`). A process that dies fails its batch's remaining
    episodes, not the sweep."""
    per_process = episodes_per_process(spec) if per_process is None else per_process
    todo = list(range(spec.episodes)) if indices is None else list(indices)
    pending: queue.SimpleQueue = queue.SimpleQueue()
    for batch in batches(todo, workers, per_process):
        pending.put(batch)
    results: list[dict] = []
    lock = threading.Lock()
    pools: list[ProcessPoolExecutor] = []
    stopping = threading.Event()

    def slot(bar) -> None:
        while True:
            try:
                batch = pending.get_nowait()
            except queue.Empty:
                return
            if stopping.is_set():
                return
            with ProcessPoolExecutor(
                max_workers=1,
                mp_context=get_context("spawn"),
                initializer=exit_with_parent,
                initargs=(os.getpid(),),
            ) as pool:
                with lock:
                    pools.append(pool)
                futures = {pool.submit(run_episode, spec, i): i for i in batch}
                for f in as_completed(futures):
                    try:
                        r = f.result()
                    except Exception as e:  # the process died (BrokenProcessPool) or could not start
                        if stopping.is_set():
                            return
                        r = error_record(spec, futures[f], f"worker process failed: {e}", "", False)
                    with lock:
                        if stopping.is_set():
                            return
                        results.append(r)
                        if on_result is not None:
                            on_result(r)
                        bar.update(1)

    with progress_bar(len(todo), progress) as bar, worker_threads_env():
        threads = [threading.Thread(target=slot, args=(bar,), daemon=True) for _ in range(max(1, workers))]
        for t in threads:
            t.start()
        try:
            for t in threads:
                t.join()
        except BaseException:  # interrupted: no record is taken from now, the workers end
            stopping.set()
            with lock:
                for pool in pools:
                    end_workers(pool)
            raise
    return sorted(results, key=lambda r: r["episode"])


def end_workers(pool: ProcessPoolExecutor) -> None:
    """Terminate `pool`'s worker processes now (an interrupted sweep computes no further)
    and wait for each to end, so that nothing writes into the sweep's folder after."""
    processes = list((getattr(pool, "_processes", None) or {}).values())  # 3.14: terminate_workers()
    for process in processes:
        process.terminate()
    pool.shutdown(wait=False, cancel_futures=True)
    for process in processes:
        process.join(5.0)
