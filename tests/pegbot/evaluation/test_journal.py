"""The sweep's journal as robust as a database's log: a torn last line cut off before the
next append, a line that does not parse or is another sweep's refused with its number, an
edited spec refused, and a sweep grown with `--resume DIR --episodes N`."""

import json

import pytest

from pegbot.evaluation import EvalSpec
from pegbot.evaluation.journal import SPEC, Journal, sweep_id
from pegbot.exceptions import UsageError
from tests.conftest import run_pegbot


def record(i: int, success: bool = True) -> dict:
    return {"episode": i, "success": success, "reason": None if success else "target lost"}


@pytest.fixture
def sweep(tmp_path):
    spec = EvalSpec(episodes=4, seed=3, out_dir=str(tmp_path))
    j = Journal(tmp_path)
    j.start(spec)
    for i in (0, 1):
        j.append(record(i))
    j.close()
    return tmp_path, spec


def test_a_torn_last_line_is_cut_off_before_the_next_append(sweep):
    d, spec = sweep
    path = d / "episodes.jsonl"
    whole = path.read_bytes()
    path.write_bytes(whole[: len(whole) - 9])  # the kill came in the middle of episode 1's line
    j = Journal(d)
    assert [r["episode"] for r in j.finished(spec)] == [0]
    j.start(spec)
    j.append(record(1, success=False))
    j.close()
    lines = path.read_text().splitlines()
    assert [json.loads(x)["episode"] for x in lines] == [0, 1]  # every line parses
    assert json.loads(lines[1])["success"] is False
    assert [r["episode"] for r in Journal(d).finished(spec)] == [0, 1]


@pytest.mark.parametrize(
    ("line", "word"),
    [
        ("not json at all", "line 2 is not JSON"),
        ('{"episode": "x", "success": true}', "line 2: not an episode record"),
        ('{"episode": 7, "success": true}', "line 2: not an episode record"),
        ('{"episode": true, "success": true}', "line 2: not an episode record"),
        ('{"episode": 1, "success": true, "sweep": "0123456789abcdef"}', "another sweep"),
    ],
)
def test_a_line_that_is_not_this_sweeps_record_is_refused_with_its_number(sweep, line, word):
    d, spec = sweep
    path = d / "episodes.jsonl"
    first = path.read_text().splitlines()[0]
    path.write_text(f"{first}\n{line}\n")
    with pytest.raises(UsageError, match=word):
        Journal(d).finished(spec)


def test_a_spec_edited_after_the_start_is_refused(sweep):
    d, spec = sweep
    data = json.loads((d / SPEC).read_text())
    data["seed"] = 4
    (d / SPEC).write_text(json.dumps(data))
    with pytest.raises(UsageError, match="edited"):
        Journal(d).saved_spec()


def test_the_sweeps_identity_ignores_its_size_and_files_not_its_draws():
    a = EvalSpec(episodes=4, seed=3)
    assert sweep_id(a) == sweep_id(EvalSpec(episodes=400, seed=3, out_dir="/x", record=False))
    assert sweep_id(a) != sweep_id(EvalSpec(episodes=4, seed=4))
    assert sweep_id(a) != sweep_id(EvalSpec(episodes=4, seed=3, joint_offset_max_rad=0.01))


def test_resume_refuses_a_journal_of_another_sweep(tmp_path):
    spec = EvalSpec(episodes=2, seed=1, out_dir=str(tmp_path))
    j = Journal(tmp_path)
    j.start(spec)
    j.append(record(0))
    j.close()
    other = EvalSpec(episodes=2, seed=2, out_dir=str(tmp_path))
    Journal(tmp_path).start(other)  # spec.json replaced by another sweep's
    r = run_pegbot("eval", "--resume", tmp_path)
    assert r.returncode == 2 and "another sweep" in r.stderr and "Traceback" not in r.stderr
    assert r.stderr.count("\n") == 1


def test_resume_cannot_shrink_a_sweep(sweep):
    d, _ = sweep
    r = run_pegbot("eval", "--resume", d, "--episodes", 3)
    assert r.returncode == 2 and "has 4 already" in r.stderr


@pytest.mark.slow
def test_a_sweep_grows_with_the_same_draws(tmp_path):
    """Two episodes, then grown to three: the first two records as they were (not run again),
    and the third the episode a three-episode sweep of that seed draws."""
    grown, whole = tmp_path / "grown", tmp_path / "whole"
    assert run_pegbot(
        "eval", "--episodes", 2, "--seed", 9, "--world", "kind", "--out", grown, "--no-record"
    ).returncode in (
        0,
        1,
    )
    before = (grown / "episodes.jsonl").read_text().splitlines()
    r = run_pegbot("eval", "--resume", grown, "--episodes", 3, "--json")
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    assert summary["episodes"] == 3 and summary["resumed_episodes"] == 2
    after = (grown / "episodes.jsonl").read_text().splitlines()
    assert after[:2] == before and len(after) == 3
    assert run_pegbot(
        "eval", "--episodes", 3, "--seed", 9, "--world", "kind", "--out", whole, "--no-record"
    ).returncode in (
        0,
        1,
    )
    keys = ("episode", "success", "reason", "hole_estimate_error_m", "joint_offset_max_abs_rad")

    def outcomes(folder):
        recs = [json.loads(x) for x in (folder / "episodes.jsonl").read_text().splitlines()]
        return sorted(tuple(rec[k] for k in keys) for rec in recs)

    assert outcomes(grown) == outcomes(whole)
    assert json.loads((grown / SPEC).read_text())["episodes"] == 3
