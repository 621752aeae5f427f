"""The regression gate: a figure more than SLOWER_SHARE worse than the reference's, scaled
by the calibration loop's ratio, is flagged (and fails with --strict); one within it is not;
a figure with no reference is shown without a verdict."""

import json

import pytest

from benchmarks import gate


@pytest.fixture
def figures(tmp_path, monkeypatch):
    folder = tmp_path / "now"
    folder.mkdir()
    reference = tmp_path / "reference.json"
    monkeypatch.setattr(gate, "REFERENCE", reference)
    monkeypatch.setattr(gate, "calibration_loop_s", lambda: 0.2)  # the machine twice as slow

    def write(planning: dict, station: dict, ref: dict):
        (folder / "planning.json").write_text(json.dumps(planning))
        (folder / "station.json").write_text(json.dumps(station))
        reference.write_text(json.dumps({"commit": "abc1234", "calibration_s": 0.1, "figures": ref}))
        return folder

    return write


def rows(folder):
    return {r["figure"]: r for r in json.loads((folder / "gate.json").read_text())["rows"]}


def test_a_figure_slower_than_the_scaled_reference_is_flagged(figures, capsys):
    folder = figures(
        {"median_plan_plus_verify_ms": 26.0, "median_verified_plan_ms": 250.0},
        {"realtime_with_camera_best": 0.8},
        {
            "plan + verify, median": 10.0,
            "whole verified plan, median": 100.0,
            "station with the camera, best engine": 2.0,
        },
    )
    assert gate.main(["--figures", str(folder)]) == 0
    r = rows(folder)
    # the reference scaled by the loop (twice as slow now): 20 ms, 200 ms, 1.0x
    assert r["plan + verify, median"]["reference"] == pytest.approx(20.0)
    assert r["plan + verify, median"]["worse_share"] == pytest.approx(0.30)  # 26 against 20: flagged
    assert r["whole verified plan, median"]["worse_share"] == pytest.approx(0.25)
    assert r["station with the camera, best engine"]["worse_share"] == pytest.approx(
        0.25
    )  # 0.8x against 1.0x
    assert r["plan + verify, median"]["goal_met"] is False
    out = capsys.readouterr().out
    assert out.count("SLOWER than the reference") == 3
    assert gate.main(["--figures", str(folder), "--strict"]) == 1


def test_within_the_share_or_without_a_reference_nothing_is_flagged(figures, capsys):
    folder = figures(
        {"median_plan_plus_verify_ms": 23.0},
        {"realtime_with_camera_best": 2.1},
        {"plan + verify, median": 10.0},
    )
    assert gate.main(["--figures", str(folder), "--strict"]) == 0
    r = rows(folder)
    assert r["plan + verify, median"]["worse_share"] == pytest.approx(0.15)
    assert r["station with the camera, best engine"]["reference"] is None
    assert r["station with the camera, best engine"]["goal_met"] is True
    assert "SLOWER" not in capsys.readouterr().out


def test_an_episodes_parts_add_up_to_its_wall_time(tmp_path):
    """The sweep benchmark's split of one episode from its run log: each phase's time, the
    station's build before the first line, the judging after `judged`, the rest between."""
    from benchmarks.sweep import episode_parts

    t = 1000.0
    events = [
        ("scenario", {}, t + 0.5),
        ("phase_start", {"phase": "search"}, t + 0.6),
        ("phase_end", {"phase": "search"}, t + 2.6),
        ("phase_start", {"phase": "visual"}, t + 2.7),
        ("phase_end", {"phase": "visual"}, t + 5.7),
        ("judged", {}, t + 5.8),
    ]
    log = tmp_path / "run.jsonl"
    log.write_text("".join(json.dumps({"event": e, "wall_time": w, **f}) + "\n" for e, f, w in events))
    parts = episode_parts(log, t, t + 6.0)
    assert parts["station build"] == pytest.approx(0.5)
    assert parts["search"] == pytest.approx(2.0) and parts["visual"] == pytest.approx(3.0)
    assert parts["judge and close"] == pytest.approx(0.2)
    assert parts["other (between phases)"] == pytest.approx(0.3)
    assert (
        sum(v for k, v in parts.items() if k != "total")
        == pytest.approx(parts["total"])
        == pytest.approx(6.0)
    )
