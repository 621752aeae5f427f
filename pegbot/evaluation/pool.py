"""The evaluation's episodes on a process pool: batches of episodes in fresh processes,
one thread per library in each, the workers ending with the sweep."""

from __future__ import annotations

import math
import os
import queue
import threading
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from concurrent.futures.process import BrokenProcessPool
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


# A worker process that dies (a crash in a native library, the machine's OOM killer) takes
# the episodes it had not finished with it; they run again in a fresh process, each at most
# this many times (an episode that kills every process it runs in gets an error record that
# says how it died).
WORKER_DEATH_RETRIES = 1


def death_cause(exitcode: int | None) -> str:
    """How a worker process ended, in words: its signal's name or its exit status."""
    import signal

    if exitcode is None:
        return "it ended in an unknown way"
    if exitcode < 0:
        try:
            return f"killed by {signal.Signals(-exitcode).name} (signal {-exitcode})"
        except ValueError:
            return f"killed by signal {-exitcode}"
    return f"exit status {exitcode}"


def run_pool(
    spec: EvalSpec,
    workers: int,
    progress: bool = True,
    per_process: int | None = None,
    indices: list[int] | None = None,
    on_result=None,
    episode_fn=run_episode,
) -> list[dict]:
    """The episodes `indices` (default all) on `workers` processes at a time, each record
    handed to `on_result` as it comes. Each batch of at most `per_process` episodes runs in
    a fresh process that ends with the batch (no worker recycling inside a pool, which
    deadlocked Python 3.11's executor once): a worker's memory is bounded by its batch
    (default `episodes_per_process(spec)`). A process that dies does not fail the sweep:
    the episodes it had not finished run again in a fresh one (WORKER_DEATH_RETRIES), and
    each record says how many of its processes died (`worker_deaths`). `episode_fn(spec, i)`
    runs episode i (a module-level function: it is sent to the workers by name)."""
    per_process = episodes_per_process(spec) if per_process is None else per_process
    todo = list(range(spec.episodes)) if indices is None else list(indices)
    pending: queue.SimpleQueue = queue.SimpleQueue()
    deaths: dict[int, int] = {}
    for batch in batches(todo, workers, per_process):
        pending.put(batch)
    results: list[dict] = []
    lock = threading.Lock()
    pools: list[ProcessPoolExecutor] = []
    stopping = threading.Event()
    running = threading.Semaphore(0)  # batches queued or under way: a slot waits for a requeued one
    outstanding = [len(todo)]

    def take(r: dict, bar) -> bool:
        with lock:
            if stopping.is_set():
                return False
            r["worker_deaths"] = deaths.get(r["episode"], 0)
            results.append(r)
            outstanding[0] -= 1
            if on_result is not None:
                on_result(r)
            bar.update(1)
            if outstanding[0] == 0:
                for _ in range(max(1, workers)):
                    running.release()
            return True

    def run_batch(batch: list[int], bar) -> None:
        with ProcessPoolExecutor(
            max_workers=1,
            mp_context=get_context("spawn"),
            initializer=exit_with_parent,
            initargs=(os.getpid(),),
        ) as pool:
            with lock:
                pools.append(pool)
            futures = {pool.submit(episode_fn, spec, i): i for i in batch}
            processes = list((getattr(pool, "_processes", None) or {}).values())
            lost: list[int] = []
            other = ""
            for f in as_completed(futures):
                try:
                    r = f.result()
                except Exception as e:  # the process died (BrokenProcessPool) or could not start
                    if stopping.is_set():
                        return
                    lost.append(futures[f])
                    if not isinstance(e, BrokenProcessPool):
                        other = f": {type(e).__name__}: {e}"
                    continue
                if not take(r, bar):
                    return
        if not lost:
            return
        for process in processes:
            process.join(5.0)
        cause = death_cause(processes[0].exitcode if processes else None) + other
        # the one process ran its batch in order: the first episode lost was under way, the
        # others had not started (they run again as they were)
        lost = [i for i in batch if i in lost]
        culprit, unstarted = lost[0], lost[1:]
        deaths[culprit] = deaths.get(culprit, 0) + 1
        if unstarted:
            pending.put(unstarted)
            running.release()
        if deaths[culprit] <= WORKER_DEATH_RETRIES:
            bar.write(f"pegbot eval: the worker died under episode {culprit} ({cause}); running it again")
            pending.put([culprit])
            running.release()
        else:
            r = error_record(
                spec, culprit, f"its worker process died {deaths[culprit]} times, last {cause}", "", False
            )
            take(r, bar)

    def slot(bar) -> None:
        while not stopping.is_set():
            try:
                batch = pending.get_nowait()
            except queue.Empty:
                with lock:
                    if outstanding[0] == 0:
                        return
                running.acquire()  # a batch requeued, or the sweep's end
                continue
            run_batch(batch, bar)

    with progress_bar(len(todo), progress) as bar, worker_threads_env():
        if not todo:
            return []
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
