"""`pegbot eval --out`: every episode journaled as it ends, each failed episode's scenario
and recording kept and reproducible with `pegbot sim`, a self-contained report whose plots
show in Chromium, and `--resume` after a kill running only what is missing."""

import html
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
# (in the kind world: these tests are of the sweep, not of the room)
FAILING = ("--episodes", "4", "--seed", "3", "--joint-offset-max", "0.3", "--workers", "2", "--world", "kind")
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


OVERLAP_SCRIPT = """<script>
window.addEventListener('load', () => setTimeout(() => {
  const labels = [...document.querySelectorAll(
    'g[class$="tick"] > text, text[class$="title"], text.annotation-text, text.legendtext')]
    .filter((e) => e.textContent.trim()).map((e) => [e.textContent, e.getBoundingClientRect()]);
  const bad = [];
  for (let i = 0; i < labels.length; i++) for (let j = i + 1; j < labels.length; j++) {
    const [a, r] = labels[i], [b, q] = labels[j];
    const w = Math.min(r.right, q.right) - Math.max(r.left, q.left);
    const h = Math.min(r.bottom, q.bottom) - Math.max(r.top, q.top);
    if (w > 1 && h > 1) bad.push([a, b]);
  }
  const out = document.createElement('pre'); out.id = 'overlaps';
  out.textContent = JSON.stringify({labels: labels.length, overlapping: bad});
  document.body.appendChild(out);
}, 1000));
</script>"""


def chromium_args(chromium, tmp_path):
    return [
        chromium,
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--hide-scrollbars",
        f"--user-data-dir={tmp_path / 'profile'}",
        f"--window-size={SCREEN_PX[0]},{SCREEN_PX[1]}",
        "--virtual-time-budget=8000",
    ]


@pytest.mark.slow
def test_the_report_is_self_contained_and_its_plots_show(sweep, tmp_path):
    import cv2

    out, _ = sweep
    page = (out / "report.html").read_text()
    assert "<script src=" not in page and "plotly" in page.lower()
    records = journal(out)
    for r in records:
        if not r["success"]:
            assert f'href="{r["files"]["recording"]}"' in page and r["reason"] in page
    # one row per episode, and what the report was made with
    assert page.count("<tr class=") == len(records)
    from pegbot import __version__

    assert f"pegbot {__version__}" in page and "commit " in page and "cores" in page
    # only the quantities the sweep varied: it drew joint offsets, and no camera offset
    assert "largest joint offset (deg)" in page and "largest camera offset (mm)" not in page
    from tests.pegbot.test_preview import chromium as find_chromium

    chromium = find_chromium()
    shot = tmp_path / "report.png"
    subprocess.run(
        [*chromium_args(chromium, tmp_path), f"--screenshot={shot}", (out / "report.html").as_uri()],
        capture_output=True,
        timeout=120,
    )
    img = cv2.imread(str(shot))
    assert img is not None and img.shape[:2] == (SCREEN_PX[1], SCREEN_PX[0])
    bgr = img.astype(int)

    def near(colour_bgr, tol=40):
        return int(np.sum(np.all(np.abs(bgr - np.array(colour_bgr)) < tol, axis=-1)))

    assert near((40, 39, 214)) > MIN_PLOT_PX  # the bins with failures and the failures' bars, red
    assert near((180, 119, 31)) > MIN_PLOT_PX  # the error histograms' blue bars
    # no label of any plot runs into another, as Chromium lays them out
    checked = tmp_path / "report_checked.html"
    checked.write_text(page.replace("</body>", OVERLAP_SCRIPT + "</body>"))
    dom = subprocess.run(
        [*chromium_args(chromium, tmp_path), "--dump-dom", checked.as_uri()],
        capture_output=True,
        text=True,
        timeout=120,
    ).stdout
    found = json.loads(html.unescape(dom.split('<pre id="overlaps">')[1].split("</pre>")[0]))
    assert found["labels"] > 50 and found["overlapping"] == [], found["overlapping"]


@pytest.mark.slow
def test_a_killed_sweep_resumes_with_only_the_missing_episodes(tmp_path):
    out = tmp_path / "sweep"
    args = ["eval", "--episodes", "4", "--seed", "11", "--workers", "1", "--world", "kind", "--out", str(out)]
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
    assert 2 <= len(before) < 4
    r = run_pegbot("eval", "--resume", out, "--json", timeout=900)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["episodes"] == 4 and summary["resumed_episodes"] == len(before)
    after = journal(out)
    assert sorted(x["episode"] for x in after) == list(range(4))  # each once
    assert after[: len(before)] == before  # what had finished stays as it was
    # the resumed episodes are those of an uninterrupted sweep: the same draws
    r = run_pegbot(
        "eval",
        "--episodes",
        "4",
        "--seed",
        "11",
        "--world",
        "kind",
        "--json",
        "--out",
        tmp_path / "whole",
        timeout=900,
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
