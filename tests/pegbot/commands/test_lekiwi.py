"""LeKiwi, the second packaged robot, on the command line: its model, kinematics, plans and
its simulated camera (its mission and its drivers are still to come, and the commands
that need them say so)."""

import json
import math

import numpy as np
import pytest

from pegbot.models.robot_folders import load_robot
from pegbot.planning.kinematics import ArmKinematics
from tests.conftest import run_pegbot

# the SO-101's CAD (so101_new_calib.urdf): the jaws' tips ("gripper_frame") at its zero pose,
# from the pan axis (m), and each link's mass (kg)
CAD_JAW_TIPS_M = (0.39136 - 0.03884, 0.0, 0.22647)
CAD_MASSES_KG = (0.147, 0.100006, 0.103, 0.104, 0.079, 0.087, 0.012)
CAD_ZERO_RAD = (0.0, 1.32701, -1.28848, -0.03853)  # the CAD's zero in pegbot's angles
PEG_BEYOND_TIPS_M = 0.030
TOL_M = 1e-4  # the CAD's figures are given to 0.01 mm


@pytest.fixture(scope="module")
def lekiwi():
    return load_robot("lekiwi")


def test_robots_lists_lekiwi_and_its_parts_kinds():
    r = run_pegbot("robots", "--json")
    assert r.returncode == 0, r.stderr
    robots = {entry["name"]: entry for entry in json.loads(r.stdout)["robots"]}
    kinds = {p["role"]: p["kind"] for p in robots["lekiwi"]["parts"]}
    assert kinds == {"actuators": "sts3215-bus", "base": "kiwi-omni", "camera": "uvc-rgb"}
    assert robots["lekiwi"]["joints"] == ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex"]


def test_model_json_gives_its_joints_limits_masses_and_parts():
    r = run_pegbot("model", "--robot", "lekiwi", "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["joints"] == ["shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex"]
    assert data["held_joints_rad"] == {"wrist_roll": 0.0, "gripper": 0.0}
    assert data["limits_rad"]["lower"][0] == pytest.approx(-math.radians(110), abs=1e-5)
    assert sorted(m for m in data["link_masses_kg"].values() if m > 0) == sorted(CAD_MASSES_KG)
    assert data["parts"] == {"actuators": "sts3215-bus", "base": "kiwi-omni", "camera": "uvc-rgb"}
    assert data["dh"]["a"][0] == pytest.approx(0.0304)


def test_fk_at_the_cads_zero_puts_the_peg_beyond_the_cads_jaw_tips(lekiwi):
    r = run_pegbot("fk", "--robot", "lekiwi", *map(str, CAD_ZERO_RAD), "--json")
    assert r.returncode == 0, r.stderr
    X_BE = np.array(json.loads(r.stdout)["X_BE"])
    p_BT = X_BE[:3, :3] @ np.array([*lekiwi.tool.p_ET, 0.0]) + X_BE[:3, 3]
    expected = np.array(CAD_JAW_TIPS_M) + [PEG_BEYOND_TIPS_M, 0.0, 0.0]
    assert np.abs(p_BT - expected).max() < TOL_M


def test_ik_the_closed_form_and_drakes_give_the_same_angles(lekiwi):
    kin = ArmKinematics.from_params(lekiwi)
    q = np.array([0.3, 1.9, -2.2, 0.2])
    p, phi = kin.tool_point(q), kin.pitch(q)
    out = {}
    for solver in ("closed-form", "drake"):
        extra = ["--solver", "drake"] if solver == "drake" else []
        r = run_pegbot(
            "ik",
            "--robot",
            "lekiwi",
            *map(str, p),
            "--phi",
            str(phi),
            "--near",
            *map(str, q),
            *extra,
            "--json",
        )
        assert r.returncode == 0, r.stderr
        out[solver] = np.array(json.loads(r.stdout)["q"])
    np.testing.assert_allclose(out["closed-form"], q, atol=1e-9)
    np.testing.assert_allclose(out["drake"], q, atol=1e-6)


def test_plan_verifies_an_insertion_within_the_sts3215s_figures():
    r = run_pegbot(
        "plan",
        "--robot",
        "lekiwi",
        "--hole",
        "0.32",
        "0",
        "0.15",
        "--from",
        "0",
        "2.0",
        "-2.9",
        "0.9",
        "--json",
    )
    assert r.returncode == 0, r.stdout + r.stderr
    data = json.loads(r.stdout)
    assert data["peak_ratio"]["torque"] < 1.0 and data["peg_stray_m"] < data["hole_clearance_m"] / 2
    frames = data["servo_frames"]
    assert frames["rate_hz"] == 30.0 and frames["channels"] == [1, 2, 3, 4]
    assert all(946 <= c[2] <= 3150 for c in frames["counts"])  # the elbow's steps in its range


@pytest.mark.parametrize(
    ("command", "what"),
    [
        (("run", "--port", "/dev/null"), "kind sts3215-bus has no driver for the real robot yet"),
        (("park", "--port", "/dev/null"), "kind sts3215-bus has no driver for the real robot yet"),
        (
            ("calibrate", "arm", "--sim", "--calibration", "none"),
            "kind sts3215-bus has no `pegbot calibrate arm`",
        ),
        (("calibrate", "camera"), "its camera's kind uvc-rgb has no `pegbot calibrate camera`"),
        (("jog", "--sim", "--channel", "1", "--us", "1500"), "takes encoder steps on its bus"),
    ],
)
def test_what_it_cannot_do_yet_is_said_in_one_line(command, what):
    r = run_pegbot(*command, "--robot", "lekiwi")
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert what in r.stderr


def test_render_gives_the_uvc_cameras_colour_and_no_depth(tmp_path):
    import cv2

    r = run_pegbot("render", "--robot", "lekiwi", "--out", tmp_path, "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["depth"] is None and not (tmp_path / "color.depth.png").exists()
    assert cv2.imread(data["color"]).shape == (480, 640, 3)


def test_jog_moves_a_bus_servo_in_steps_without_a_pulse_width(lekiwi):
    from pegbot.models.servo_codec import ServoCodec

    r = run_pegbot("jog", "--sim", "--robot", "lekiwi", "--joint", "shoulder_pan", "--to", "0.1", "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["pulse_us"] is None and data["q_rad"] == pytest.approx(0.1)
    assert data["count"] == int(ServoCodec.from_params(lekiwi).encode(np.array([0.1, *lekiwi.home_q[1:]]))[0])


def test_a_board_out_of_its_reach_is_refused_in_one_line(tmp_path):
    """The tracked robot's board (0.25 m beside the path, 0.15 m high): too near and too low
    for the SO-101's level insertions."""
    scenario = tmp_path / "tracked.toml"
    scenario.write_text("[target]\nlateral = 0.25\nheight = 0.15\n")
    r = run_pegbot("sim", "--robot", "lekiwi", "--scenario", scenario)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr
    assert "is out of this arm's reach" in r.stderr
