"""`pegbot eval --out`: every episode journaled as it ends, each failed episode's scenario
and recording kept and reproducible with `pegbot sim`, a self-contained report whose plots
show in Chromium, and `--resume` after a kill running only what is missing."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from tests.conftest import run_pegbot

# joint offsets this large make most episodes fail quickly, and in several ways
FAILING = ("--episodes", "4", "--seed", "3", "--joint-offset-max", "0.3", "--workers", "2")
SCREEN_PX = (1300, 2400)
MIN_PLOT_PX = 500  # marker and bar pixels of each colour the screenshot must show


@pytest.fixture(scope="module")
def sweep(tmp_path_factory):
    out = tmp_path_factory.mktemp("eval") / "sweep"
    r = run_pegbot("eval", *FAILING, "--out", out, "--json", timeout=900)
    assert r.returncode == 0, r.stderr
    return out, json.loads(r.stdout)


def journal(out):
    return [json.loads(x) for x in (out / "episodes.jsonl").read_text().splitlines()]


@pytest.mark.slow
def test_failed_episodes_keep_their_files_and_run_again_the_same(sweep):
    out, summary = sweep
    records = journal(out)
    assert sorted(r["episode"] for r in records) == list(range(4))
    failed = [r for r in records if not r["success"]]
    assert failed and summary["successes"] == 4 - len(failed)
    for r in records:
        folder = out / "episodes" / f"{r['episode']:03d}"
        assert folder.is_dir() == (not r["success"])
    for r in failed:
        assert (out / r["files"]["scenario"]).is_file() and (out / r["files"]["recording"]).is_file()
    r0 = failed[0]
    args = r0["reproduce"].split()[1:]
    again = run_pegbot(*args, "--json", timeout=600)
    data = json.loads(again.stdout)
    assert (data["success"], data["reason"]) == (False, r0["reason"])
    # the failure's recording opens and replays as it ran
    rep = run_pegbot("replay", out / r0["files"]["recording"], "--json", "--calibration", "none")
    assert json.loads(rep.stdout)["same"] is True, rep.stdout + rep.stderr


@pytest.mark.slow
def test_the_report_is_self_contained_and_its_plots_show(sweep, tmp_path):
    import cv2

    out, _ = sweep
    page = (out / "report.html").read_text()
    assert "<script src=" not in page and "plotly" in page.lower()
    for r in journal(out):
        if not r["success"]:
            assert f'href="{r["files"]["recording"]}"' in page and r["reason"] in page
    from tests.pegbot.test_preview import chromium as find_chromium

    chromium = find_chromium()
    shot = tmp_path / "report.png"
    subprocess.run(
        [
            chromium,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--hide-scrollbars",
            f"--window-size={SCREEN_PX[0]},{SCREEN_PX[1]}",
            "--virtual-time-budget=5000",
            f"--screenshot={shot}",
            (out / "report.html").as_uri(),
        ],
        capture_output=True,
        timeout=120,
    )
    img = cv2.imread(str(shot))
    assert img is not None and img.shape[:2] == (SCREEN_PX[1], SCREEN_PX[0])
    bgr = img.astype(int)

    def near(colour_bgr, tol=40):
        return int(np.sum(np.all(np.abs(bgr - np.array(colour_bgr)) < tol, axis=-1)))

    assert near((40, 39, 214)) > MIN_PLOT_PX  # the failed episodes' red markers and bars
    assert near((180, 119, 31)) > MIN_PLOT_PX  # the error histograms' blue bars


@pytest.mark.slow
def test_a_killed_sweep_resumes_with_only_the_missing_episodes(tmp_path):
    out = tmp_path / "sweep"
    args = ["eval", "--episodes", "6", "--seed", "11", "--workers", "1", "--out", str(out)]
    p = subprocess.Popen(
        [sys.executable, "-m", "pegbot", *args],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.monotonic() + 600
    while time.monotonic() < deadline:
        lines = (out / "episodes.jsonl").read_text().splitlines() if (out / "episodes.jsonl").exists() else []
        if len(lines) >= 2:
            break
        time.sleep(0.2)
    os.killpg(p.pid, signal.SIGKILL)  # the sweep and its workers, at once
    p.wait()
    before = journal(out)
    assert 2 <= len(before) < 6
    r = run_pegbot("eval", "--resume", out, "--json", timeout=900)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["episodes"] == 6 and summary["resumed_episodes"] == len(before)
    after = journal(out)
    assert sorted(x["episode"] for x in after) == list(range(6))  # each once
    assert after[: len(before)] == before  # what had finished stays as it was
    # the resumed episodes are those of an uninterrupted sweep: the same draws
    r = run_pegbot(
        "eval", "--episodes", "6", "--seed", "11", "--json", "--out", tmp_path / "whole", timeout=900
    )
    assert json.loads(r.stdout)["successes"] == summary["successes"]
    whole = {e["episode"]: e for e in journal(tmp_path / "whole")}
    assert [(whole[e["episode"]]["success"], whole[e["episode"]]["reason"]) for e in after] == [
        (e["success"], e["reason"]) for e in after
    ]


def test_resume_refuses_a_changed_sweep_and_a_folder_it_did_not_write(tmp_path):
    r = run_pegbot("eval", "--resume", tmp_path)
    assert r.returncode == 2 and "episodes.jsonl" in r.stderr
    (tmp_path / "episodes.jsonl").write_text("")
    (tmp_path / "spec.json").write_text("{}")
    r = run_pegbot("eval", "--resume", tmp_path, "--episodes", "9")
    assert r.returncode == 2 and "not a pegbot eval spec (missing keys" in r.stderr
    (tmp_path / "episodes.jsonl").write_text('{"episode": 0}\n')
    r = run_pegbot("eval", "--out", tmp_path)
    assert r.returncode == 2 and "--resume" in r.stderr and "Traceback" not in r.stderr


@pytest.mark.slow
def test_no_record_keeps_the_scenarios_only(tmp_path):
    out = tmp_path / "sweep"
    two = ("--episodes", "2", *FAILING[2:])
    r = run_pegbot("eval", *two, "--out", out, "--no-record", "--json", timeout=900)
    assert r.returncode == 0, r.stderr
    failed = [x for x in journal(out) if not x["success"]]
    assert failed
    for x in failed:
        assert "recording" not in x["files"] and (out / x["files"]["scenario"]).is_file()
        assert not list((out / "episodes").glob("*/run.mcap"))
