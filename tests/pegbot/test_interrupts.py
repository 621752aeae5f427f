"""Interrupts that lose nothing: SIGINT, SIGTERM and SIGHUP of `sim --record`, `eval --out`
and `design --out` each end the command with one line and 128 + the signal's number, no
traceback, files that readers open (never a hidden .part), workers that stop computing,
and a sweep that resumes to the outcomes of one never interrupted."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.conftest import ros2_messages, run_pegbot

START_S = 120  # the longest a command takes to reach the point the test interrupts it at
STOP_S = 30  # the longest an interrupted command may take to end (it finishes one file)


def _default_signals() -> None:
    """In the child: SIGINT and SIGHUP at their defaults, as a terminal's command has them
    (a test run under `nohup`, or as a shell's background job, has them ignored, and pegbot
    keeps a signal ignored that it was started ignoring)."""
    for s in (signal.SIGINT, signal.SIGHUP):
        signal.signal(s, signal.SIG_DFL)


def start(*args, cwd=None):
    return subprocess.Popen(
        [sys.executable, "-m", "pegbot", *map(str, args)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=cwd,
        preexec_fn=_default_signals,
        env={**os.environ, "PYTHONFAULTHANDLER": "1"},  # SIGABRT prints every thread's stack
    )


def wait_for(p, ready, what: str) -> None:
    deadline = time.monotonic() + START_S
    while not ready():
        assert p.poll() is None, p.communicate()
        assert time.monotonic() < deadline, f"never {what}"
        time.sleep(0.1)


def children(pid: int) -> list[int]:
    r = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True)
    return [int(x) for x in r.stdout.split()]


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    r = subprocess.run(["ps", "-o", "stat=", "-p", str(pid)], capture_output=True, text=True)
    return bool(r.stdout.strip()) and not r.stdout.strip().startswith("Z")


def interrupt(p, signum) -> tuple[float, str]:
    """Send `signum`; the seconds until `p` ended and its own stderr lines (Drake's INFO out)."""
    t0 = time.monotonic()
    p.send_signal(signum)
    try:
        _, err = p.communicate(timeout=STOP_S + 30)
    except subprocess.TimeoutExpired:  # where it hangs, for the failure's message
        p.send_signal(signal.SIGABRT)
        _, err = p.communicate(timeout=30)
        pytest.fail(f"still running {STOP_S + 30} s after {signal.Signals(signum).name}:\n{err[-6000:]}")
    lines = [x for x in err.strip().splitlines() if not x.startswith("INFO:drake:") and "%|" not in x]
    assert "Traceback" not in err, err
    return time.monotonic() - t0, lines


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=lambda s: s.name)
def test_an_interrupted_recording_is_a_readable_mcap_up_to_the_interrupt(tmp_path, signum):
    out, log = tmp_path / "r.mcap", tmp_path / "run.jsonl"
    p = start("sim", "--record", out, "--log", log)

    def recording():  # some frames in, and the mission under way with phases still to run
        parts = list(tmp_path.glob(".r.mcap.*.part"))
        started = log.is_file() and '"phase": "align"' in log.read_text()
        return started and bool(parts) and parts[0].stat().st_size > 2_000_000

    wait_for(p, recording, "recorded frames")
    took, lines = interrupt(p, signum)
    assert p.returncode == 128 + signum and took < STOP_S
    assert lines == [f"pegbot sim: interrupted ({signum.name}); kept: recording {out}"]
    assert sorted(x.name for x in tmp_path.iterdir()) == ["r.mcap", "run.jsonl"]  # no .part beside it
    assert '"event": "mission_end"' not in log.read_text()  # interrupted before it ended
    topics: dict[str, int] = {}
    for topic, _ in ros2_messages(out):
        topics[topic] = topics.get(topic, 0) + 1
    assert topics["/camera/color/image_raw"] >= 1 and topics["/joint_states"] >= 1
    assert run_pegbot("log", out).returncode == 0


def test_a_refused_scenario_leaves_no_recording(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[target]\nheight = -1.0\n")
    r = run_pegbot("sim", "--scenario", bad, "--record", tmp_path / "r.mcap")
    assert r.returncode == 2
    assert sorted(x.name for x in tmp_path.iterdir()) == ["bad.toml"]  # not even a 0-byte .part


@pytest.mark.slow
def test_an_interrupted_design_stops_at_once_and_writes_nothing(tmp_path):
    out = tmp_path / "design"
    p = start("design", "--a2", "0.08", "0.14", "--a3", "0.12", "0.2", "--steps", "6", "--out", out)
    time.sleep(8)  # the workers are computing candidates
    assert p.poll() is None
    workers = children(p.pid)
    took, lines = interrupt(p, signal.SIGTERM)
    assert p.returncode == 143 and took < STOP_S, took
    assert workers and not [w for w in workers if alive(w)]  # they compute no further
    assert lines == ["pegbot design: interrupted (SIGTERM); nothing written"]
    assert not out.exists() or not list(out.iterdir())


@pytest.mark.slow
def test_an_interrupted_sweep_keeps_its_journal_and_resumes_to_the_same_outcomes(tmp_path):
    sweep, whole = tmp_path / "sweep", tmp_path / "whole"
    p = start("eval", "--episodes", 3, "--seed", 11, "--workers", 1, "--world", "kind", "--out", sweep)
    journal = sweep / "episodes.jsonl"
    wait_for(p, lambda: journal.is_file() and journal.read_text().count("\n") >= 1, "finished an episode")
    workers = children(p.pid)
    took, lines = interrupt(p, signal.SIGINT)
    assert not [w for w in workers if alive(w)]
    assert p.returncode == 130 and took < STOP_S
    (line,) = lines
    assert line.startswith(f"pegbot eval: interrupted (SIGINT); kept: the sweep's journal {journal}")
    done = [json.loads(x)["episode"] for x in journal.read_text().splitlines()]
    assert journal.read_text().endswith("\n") and len(done) < 3
    episodes = sweep / "episodes"
    kept = {int(f.name) for f in episodes.iterdir()} if episodes.is_dir() else set()
    assert kept <= set(done)  # the episode under way left nothing
    r = run_pegbot("eval", "--resume", sweep, "--json", timeout=600)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["resumed_episodes"] == len(done)
    r = run_pegbot(
        "eval",
        "--episodes",
        3,
        "--seed",
        11,
        "--workers",
        1,
        "--world",
        "kind",
        "--out",
        whole,
        "--json",
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    keys = ("episode", "success", "reason", "hole_estimate_error_m", "insertion_error_m")

    def outcomes(folder: Path):
        recs = [json.loads(x) for x in (folder / "episodes.jsonl").read_text().splitlines()]
        return sorted(tuple(rec[k] for k in keys) for rec in recs)

    assert outcomes(sweep) == outcomes(whole)


@pytest.fixture
def handlers():
    """pegbot's handlers installed for the test (over a runner's that ignores a signal, as
    an xdist worker ignores SIGINT), the runner's put back after it."""
    from pegbot import interrupts

    saved = {s: signal.getsignal(s) for s in interrupts.SIGNALS}
    for s in interrupts.SIGNALS:
        signal.signal(s, signal.SIG_DFL)
    interrupts.install()
    yield interrupts
    for s, h in saved.items():
        signal.signal(s, h)


class _Calls:
    def __init__(self):
        self.seen = []

    def frame(self, x):
        self.seen.append(x)

    def close(self):
        return self.seen


def test_a_signal_during_a_sinks_handoff_comes_after_the_call_is_queued(handlers, monkeypatch):
    """A signal that comes while the run's thread hands a call to a sink's thread (a bounded
    queue's put: its lock taken) is raised once the call is queued, never half-way with
    the lock held, and the sink still gets every call and closes."""
    import queue

    from pegbot.recording.tap import ThreadedSink

    real_put = queue.Queue.put

    def put_under_a_signal(self, item, *args, **kwargs):
        if item is not None and item[0] == "frame":
            signal.raise_signal(signal.SIGTERM)  # its handler runs at the next bytecode
        return real_put(self, item, *args, **kwargs)

    sink = ThreadedSink(_Calls())
    monkeypatch.setattr(queue.Queue, "put", put_under_a_signal)
    with pytest.raises(handlers.Interrupted) as e:
        sink.frame(1)
    assert e.value.exit_status == 128 + signal.SIGTERM
    monkeypatch.undo()
    assert sink.close() == [1]


def test_shielding_in_another_thread_leaves_the_main_threads_signals_alone(handlers):
    """Only the main thread runs signal handlers: a shield taken in another thread neither
    defers the main thread's signals nor counts against its own shields."""
    import threading

    inside, release = threading.Event(), threading.Event()

    def hold():
        with handlers.shielded():
            inside.set()
            release.wait(10)

    t = threading.Thread(target=hold)
    t.start()
    inside.wait(10)
    try:
        with pytest.raises(handlers.Interrupted):
            signal.raise_signal(signal.SIGINT)
            for _ in range(10):  # the handler runs at a bytecode boundary
                pass
    finally:
        release.set()
        try:  # a signal the other thread's shield held back would come now: the test fails
            t.join(10)
        except handlers.Interrupted:
            pytest.fail("a shield in another thread held back the main thread's signal")
