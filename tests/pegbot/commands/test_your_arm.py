"""A builder's own arm: `pegbot model new` writes it, the commands run on it, `pegbot
design` sizes one. The second arm (other lengths and masses) runs the whole path: plan,
sim (plain and through the firmware), calibrate arm --sim, eval."""

import json

import numpy as np
import pytest

from pegbot.design import placements
from pegbot.models import load_robot_params
from pegbot.planning.workspace import placement_hole_B
from tests.conftest import require_toolchain, run_pegbot
from tests.pegbot.commands.test_calibrate import PITCH_TOL_RAD, TRUTH, YAW_TOL_RAD

SECOND_ARM = ("--a", 0.12, 0.15, 0.09, "--link-mass", 0.09, 0.10, 0.12)
USABLE_SHARE_TOL = 1e-12
PEG_CLEARANCE_KINDS = (
    "collision: board / link4 (wall / peg) at t = N s",
    "lateral error N mm beyond the N mm clearance",
)


@pytest.fixture(scope="module")
def second_arm(tmp_path_factory):
    out = tmp_path_factory.mktemp("second-arm")
    r = run_pegbot("model", "new", "--out", out, *SECOND_ARM, "--json")
    assert r.returncode == 0, r.stderr
    return out / "robot.toml", json.loads(r.stdout)


def test_model_new_writes_an_arm_that_loads_with_its_table_from_the_urdf(second_arm):
    toml, data = second_arm
    assert data["dh"]["a"] == pytest.approx([0.0, 0.12, 0.15, 0.09], abs=1e-12)
    assert data["pitch_links_kg"] == pytest.approx(0.31, abs=1e-9)
    assert data["search_view_margin_px"] > 0
    r = run_pegbot("model", "--params", toml, "--json")
    assert r.returncode == 0, r.stderr
    model = json.loads(r.stdout)
    assert model["dh"] == data["dh"] and model["dh_source"].startswith("arm.urdf")
    assert load_robot_params(toml).home_q.tolist() == pytest.approx(data["home_q_rad"], abs=0.0)


def test_the_second_arm_plans_and_verifies_an_insertion(second_arm):
    toml, _ = second_arm
    r = run_pegbot("plan", "--params", toml, "--hole", 0, -0.25, 0.05, "--json")
    assert r.returncode == 0, r.stderr
    plan = json.loads(r.stdout)
    assert plan["feasible"] and plan["verification"]["passed"]


@pytest.mark.parametrize(
    "args, words",
    [
        (("--a", 0.0, 0.15, 0.09), "positive"),
        (("--a", 120, 150, 90), "metres?"),
        (("--a", 0.12, 0.15, 0.01), "peg"),
        (("--a", 0.12, 0.15, 0.09, "--servo", "SG90"), "MG996R"),
        (("--a", 0.12, 0.15, 0.09, "--link-mass", 0.01, 0.1, 0.12), "carries"),
        (("--a", 0.08, 0.2, 0.095), "see every hole"),  # no search pose sees the task's range
    ],
)
def test_model_new_refuses_what_cannot_be_an_arm_in_one_line(tmp_path, args, words):
    r = run_pegbot("model", "new", "--out", tmp_path / "arm", *args)
    assert r.returncode == 2
    assert words in r.stderr and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not (tmp_path / "arm").exists()


def test_model_new_never_overwrites_an_arm(second_arm):
    toml, _ = second_arm
    before = toml.read_text()
    r = run_pegbot("model", "new", "--out", toml.parent, *SECOND_ARM)
    assert r.returncode == 2 and "already" in r.stderr
    assert toml.read_text() == before


def test_a_board_out_of_the_arms_reach_is_refused_naming_it(tmp_path):
    short = tmp_path / "short"
    assert run_pegbot("model", "new", "--out", short, "--a", 0.08, 0.10, 0.06).returncode == 0
    r = run_pegbot("eval", "--episodes", 1, "--params", short / "robot.toml")
    assert r.returncode == 2 and "out of this arm's reach" in r.stderr and "Traceback" not in r.stderr
    scenario = tmp_path / "far.toml"
    scenario.write_text("[target]\nlateral = 0.40\nheight = 0.15\n")
    r = run_pegbot("sim", "--scenario", scenario)
    assert r.returncode == 2 and "0.4 m from the path" in r.stderr


@pytest.mark.slow
@pytest.mark.parametrize("firmware", [False, True], ids=["sim", "firmware"])
def test_the_second_arms_mission_succeeds_in_simulation_and_through_the_firmware(second_arm, firmware):
    if firmware:
        require_toolchain()
    toml, _ = second_arm
    r = run_pegbot("sim", "--params", toml, "--json", *(["--firmware"] if firmware else []), timeout=600)
    assert r.returncode == 0, r.stderr
    report = json.loads(r.stdout)
    assert report["success"], report["reason"]


@pytest.mark.slow
def test_the_second_arm_calibrates_and_its_sweep_succeeds(second_arm, tmp_path):
    toml, _ = second_arm
    scenario = tmp_path / "errors.toml"
    scenario.write_text("[calibration_error]\n" + "".join(f"{k} = {v}\n" for k, v in TRUTH.items()))
    out = tmp_path / "calibration.toml"
    r = run_pegbot(
        "calibrate", "arm", "--sim", "--params", toml, "--scenario", scenario, "--out", out, "--json"
    )
    assert r.returncode == 0, r.stderr
    err = np.abs(np.array(json.loads(r.stdout)["joint_offsets_rad"]) - TRUTH["joint_offsets"])
    assert err[0] < YAW_TOL_RAD and np.all(err[1:] < PITCH_TOL_RAD), np.degrees(err)
    r = run_pegbot("eval", "--episodes", 4, "--params", toml, "--calibration", "none", "--json", timeout=900)
    assert r.returncode == 0, r.stderr
    summary = json.loads(r.stdout)
    # as on the packaged arm, which fails one of these four draws the same way: the peg at
    # the round hole's wall (issue 29's clearance), nothing of the arm's own
    assert summary["episodes"] == 4 and summary["successes"] >= 3, summary["failures"]
    assert all(kind in PEG_CLEARANCE_KINDS for kind in summary["failures"]), summary["failures"]


@pytest.mark.slow
def test_design_finds_the_packaged_arm_feasible_and_its_edge_is_the_planners(tmp_path):
    r = run_pegbot(
        "design",
        "--a2",
        0.08,
        0.1004,
        "--a3",
        0.17,
        0.17,
        "--steps",
        2,
        "--json",
        "--out",
        tmp_path,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert (tmp_path / "design.png").stat().st_size > 0 and json.loads(
        (tmp_path / "design.json").read_text()
    ) == data
    by_a2 = {c["a_m"][0]: c for c in data["candidates"]}
    packaged, short = by_a2[0.1004], by_a2[0.08]
    assert packaged["reach_share"] == 1.0
    assert packaged["torque_share_max"] <= data["usable_torque_fraction"] + USABLE_SHARE_TOL
    assert data["best"] == packaged  # the only one that plans every placement
    assert short["reach_share"] < 1.0 and short["mass_kg"] < packaged["mass_kg"]
    # the edge: a placement that limits the shorter arm is one pegbot plan refuses on it,
    # and plans on the packaged arm
    limit = short["limited_by"][0]
    assert limit["placement"] in [list(p) for p in placements()]
    arm = tmp_path / "short-arm"
    assert run_pegbot("model", "new", "--out", arm, "--a", 0.08, 0.17, 0.095).returncode == 0
    p, axis = placement_hole_B(*limit["placement"], float(load_robot_params().p_CarB[2]))
    hole = ["--hole", *p, "--axis", *axis]
    refused = run_pegbot("plan", "--params", arm / "robot.toml", *hole, "--json")
    assert refused.returncode != 0 and json.loads(refused.stdout)["constraint"] == limit["constraint"]
    assert run_pegbot("plan", *hole).returncode == 0


@pytest.mark.parametrize(
    "args, words",
    [
        (("--a2", 0.2, 0.1, "--a3", 0.1, 0.2), "MIN <= MAX"),
        (("--a2", 100, 120, "--a3", 0.1, 0.2), "metres?"),
        (("--a2", 0.1, 0.12, "--a3", 0.1, 0.2, "--steps", 1), "--steps"),
        (("--a2", 0.1, 0.12, "--a3", 0.1, 0.2, "--supply-voltage", 12), "4.8-6 V"),
        (("--a2", 0.1, 0.12, "--a3", 0.1, 0.2, "--a4", 0.01, 0.02), "peg"),
        (("--a2", 0.1, 0.12, "--a3", 0.1, 0.2, "--servo", "SG90"), "MG996R"),
    ],
)
def test_design_refuses_bad_ranges_in_one_line(tmp_path, args, words):
    r = run_pegbot("design", *args, "--out", tmp_path / "d")
    assert r.returncode == 2
    assert words in r.stderr and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
    assert not (tmp_path / "d").exists()
