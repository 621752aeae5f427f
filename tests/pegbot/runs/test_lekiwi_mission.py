"""LeKiwi's whole mission in simulation (`pegbot sim --robot lekiwi`): the omniwheel base
searches, aligns sideways too, the hole is measured from colour alone (the rings' print
scale fitted against the drilled rim), the STS3215s' droop read off their encoders, and
the peg goes in; judged from the simulator's truth."""

import json

import pytest

from tests.conftest import run_pegbot

# one run's monocular estimate at the measure pose (the 1 mm is a sweep's median;
# a board turned 0.15 rad, 0.38 m out and low comes in at 1.1 mm)
HOLE_TOL_M = 0.0015
CLEARANCE_M = 0.002  # the packaged board's: the 6 mm hole, the 4 mm peg


def records(log):
    return [json.loads(line) for line in log.read_text().splitlines()]


@pytest.mark.slow
@pytest.mark.parametrize(
    "target",
    ["", "[target]\nlateral = 0.38\nheight = 0.21\nyaw = 0.15\nx = 0.6\n"],
    ids=["default", "turned-far-low"],
)
def test_lekiwi_inserts_the_peg(tmp_path, target):
    """...and its recording replays to the same sightings (the encoders' angles on
    /joint_states, the print scale learned as the mission learned it)."""
    scenario, log, rec = tmp_path / "s.toml", tmp_path / "run.jsonl", tmp_path / "r.mcap"
    scenario.write_text(target)
    args = ("--scenario", scenario, "--log", log, "--record", rec, "--json")
    r = run_pegbot("sim", "--robot", "lekiwi", *args)
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["success"], report["reason"]
    assert report["hole_estimate_error_m"] < HOLE_TOL_M
    assert report["insertion_error_m"] < CLEARANCE_M
    ends = {x["phase"]: x for x in records(log) if x.get("event") == "phase_end"}
    starts = {x["phase"]: x for x in records(log) if x.get("event") == "phase_start"}
    db = 0.002  # lekiwi's base_control.dead_band_m
    assert abs(starts["align"]["sideways_m"]) > db  # the board was not where the arm inserts
    assert abs(ends["align"]["sideways_m"]) < db and abs(ends["align"]["offset_m"]) < db
    replayed = run_pegbot("replay", rec, "--robot", "lekiwi", "--json")
    assert replayed.returncode == 0, replayed.stderr
    assert json.loads(replayed.stdout)["same"]
