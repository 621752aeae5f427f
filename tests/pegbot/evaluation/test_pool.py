"""`pegbot eval`'s worker processes: they end with the sweep (a killed sweep leaves nothing
running) and start with one thread per library."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from pegbot.evaluation.pool import WORKER_THREADS_ENV, worker_threads_env


def _children(pid: int) -> list[int]:
    out = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            out.append(int(stat.parent.name))
    return out


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def test_killing_the_sweep_ends_its_workers():
    sweep = subprocess.Popen(
        [sys.executable, "-m", "pegbot", "eval", "--episodes", "4", "--workers", "2", "--json"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        env=os.environ | {"PEGBOT_CALIBRATION": ""},
    )
    try:
        deadline = time.monotonic() + 60
        workers: list[int] = []
        while time.monotonic() < deadline and len(workers) < 2:
            workers = [
                c for c in _children(sweep.pid) if "spawn_main" in Path(f"/proc/{c}/cmdline").read_text()
            ]
            time.sleep(0.2)
        assert len(workers) >= 2, "the sweep started no workers"
        time.sleep(3.0)  # the workers are importing and building their stations
    finally:
        sweep.send_signal(signal.SIGKILL)
        sweep.wait()
    deadline = time.monotonic() + 10.0
    while time.monotonic() < deadline and any(_alive(w) for w in workers):
        time.sleep(0.2)
    assert not any(_alive(w) for w in workers)


def test_an_episode_that_calibrates_counts_as_two_stations_in_a_batch(monkeypatch):
    import pegbot.models.drake_compat as compat
    from pegbot.evaluation import EvalSpec
    from pegbot.evaluation.pool import EPISODES_PER_PROCESS, batches, episodes_per_process

    monkeypatch.setattr(compat, "frees_python_systems", lambda: False)  # as on pydrake 1.51
    plain, calibrating = EvalSpec(200), EvalSpec(200, calibrate=True)
    assert episodes_per_process(plain) == EPISODES_PER_PROCESS
    assert episodes_per_process(calibrating) == EPISODES_PER_PROCESS // 2
    batches = batches(200, 2, episodes_per_process(calibrating))
    assert sorted(i for b in batches for i in b) == list(range(200))
    assert max(len(b) for b in batches) == EPISODES_PER_PROCESS // 2


def test_a_drake_that_frees_stations_runs_each_workers_share_in_one_process(monkeypatch):
    import pegbot.models.drake_compat as compat
    from pegbot.evaluation import EvalSpec
    from pegbot.evaluation.pool import batches, episodes_per_process

    monkeypatch.setattr(compat, "frees_python_systems", lambda: True)
    for spec in (EvalSpec(200), EvalSpec(200, calibrate=True), EvalSpec(3)):
        assert episodes_per_process(spec) == spec.episodes
    assert [len(b) for b in batches(200, 2, episodes_per_process(EvalSpec(200)))] == [100, 100]


def _report_env(q) -> None:
    q.put({k: os.environ.get(k) for k in WORKER_THREADS_ENV})


def test_pool_workers_start_with_one_thread_per_library(monkeypatch):
    """A process the pool spawns sees one thread for BLAS, OpenMP and llvmpipe (a value the
    user set is kept), and the parent's environment is as it was afterwards."""
    from multiprocessing import get_context

    monkeypatch.delenv("OPENBLAS_NUM_THREADS", raising=False)
    monkeypatch.setenv("OMP_NUM_THREADS", "3")
    ctx = get_context("spawn")
    q = ctx.Queue()
    with worker_threads_env():
        p = ctx.Process(target=_report_env, args=(q,))
        p.start()
        seen = q.get(timeout=60)
        p.join(60)
    assert seen["OPENBLAS_NUM_THREADS"] == "1" and seen["LP_NUM_THREADS"] == "1"
    assert seen["OMP_NUM_THREADS"] == "3"
    assert "OPENBLAS_NUM_THREADS" not in os.environ and os.environ["OMP_NUM_THREADS"] == "3"


DIE_ENV = "PEGBOT_TEST_DIE"  # "episodes to kill their worker:folder for the marks"


def _die_on_some(spec, i: int) -> dict:
    """A stand-in episode: it kills its own process (as a native crash would) the first time
    for each episode listed in DIE_ENV, and every time for one listed with a '!'."""
    listed, folder = os.environ[DIE_ENV].split(":", 1)
    names = listed.split(",")
    mark = Path(folder) / f"{i}.died"
    if f"{i}!" in names or (str(i) in names and not mark.exists()):
        mark.touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return {"episode": i, "success": True, "reason": None, "pid": os.getpid()}


def test_the_episodes_of_a_worker_that_died_run_again(monkeypatch, tmp_path):
    """A worker killed under an episode loses no record and fails no episode: the episodes
    was running runs again in a fresh process (its record counts the death), as do those it
    had not started; one that kills every process it runs in ends as an error that names the
    signal."""
    from pegbot.evaluation import EvalSpec
    from pegbot.evaluation.pool import WORKER_DEATH_RETRIES, run_pool

    monkeypatch.setenv(DIE_ENV, f"1,4!:{tmp_path}")
    seen = []
    results = run_pool(
        EvalSpec(6), 2, progress=False, per_process=3, episode_fn=_die_on_some, on_result=seen.append
    )
    assert [r["episode"] for r in results] == list(range(6)) and len(seen) == 6
    by = {r["episode"]: r for r in results}
    assert by[1]["success"] and by[1]["worker_deaths"] == 1
    assert not by[4]["success"] and by[4]["worker_deaths"] == WORKER_DEATH_RETRIES + 1
    assert "SIGKILL" in by[4]["reason"] and by[4]["pid"] is None
    # episodes 2 and 5 had not started when their batches' workers died: run in a fresh one
    assert all(by[i]["success"] and by[i]["worker_deaths"] == 0 for i in (0, 2, 3, 5))
    assert by[1]["pid"] != by[0]["pid"] and by[5]["pid"] != by[3]["pid"]
