"""One source for the arm: the DH table read from the URDF's joints, checked to be a
yaw-plus-three-pitch arm, and robot.toml's [arm.dh] refused where it disagrees."""

import json

import numpy as np
import pytest

from pegbot.models import load_robot_params
from pegbot.models.params import DEFAULT_PARAMS_FILE
from pegbot.models.plant import build_arm_plant
from pegbot.models.urdf_arm import dh_from_urdf
from pegbot.planning.kinematics import ArmKinematics
from tests.conftest import run_pegbot

DATA = DEFAULT_PARAMS_FILE.parent
URDF = (DATA / "arm.urdf").read_text()
POSITION_TOL_M = 1e-9
N_CONFIGS = 200


def robot_files(tmp_path, urdf_text=URDF, dh=True, a=None, tool="tool"):
    """A robot.toml in tmp_path pointing at `urdf_text` (and the packaged car), with the
    packaged [arm.dh] (its `a` replaced by `a`) or none."""
    (tmp_path / "arm.urdf").write_text(urdf_text)
    text = DEFAULT_PARAMS_FILE.read_text().replace('urdf = "car.urdf"', f'urdf = "{DATA / "car.urdf"}"')
    text = text.replace('tool_frame = "tool"', f'tool_frame = "{tool}"')
    if a is not None:
        text = text.replace("a = [0.0, 0.1004, 0.170, 0.095]", f"a = {a}")
    if not dh:
        start, end = text.index("[arm.dh]"), text.index("[car]")
        text = text[:start] + text[end:]
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return path


def test_the_packaged_urdf_gives_the_packaged_table_bit_for_bit(params):
    table = dh_from_urdf(params.arm_urdf, params.base_frame, params.joint_names, params.tool_frame)
    assert tuple(table["alpha"]) == params.dh.alpha
    assert tuple(table["a"]) == params.dh.a and tuple(table["d"]) == params.dh.d
    assert "agrees" in params.dh_source


def test_another_arms_urdf_alone_gives_its_table_and_drake_agrees(tmp_path):
    """Other link lengths in the URDF and no [arm.dh]: the DH forward kinematics of the
    table read from it against Drake's of the same URDF."""
    urdf = (
        URDF.replace('<origin xyz="0.1004 0 0" rpy="0 0 0"/>', '<origin xyz="0.12 0 0" rpy="0 0 0"/>')
        .replace('<origin xyz="0.170 0 0" rpy="0 0 0"/>', '<origin xyz="0.15 0 0" rpy="0 0 0"/>')
        .replace('<origin xyz="0.095 0 0" rpy="0 0 0"/>', '<origin xyz="0.09 0 0" rpy="0 0 0"/>')
    )
    params = load_robot_params(robot_files(tmp_path, urdf, dh=False))
    assert params.dh.a == (0.0, 0.12, 0.15, 0.09) and "agrees" not in params.dh_source
    kin = ArmKinematics.from_params(params)
    worst = max(np.abs(X_BE - kin.fk(q)).max() for q, X_BE in drake_fk(params, 7))
    assert worst < POSITION_TOL_M


def drake_fk(params, seed: int):
    """(q, X_BE) of N_CONFIGS seeded configurations in the limits, X_BE from Drake's plant."""
    arm = build_arm_plant(params)
    ctx = arm.plant.CreateDefaultContext()
    for q in np.random.default_rng(seed).uniform(params.limits.lower, params.limits.upper, (N_CONFIGS, 4)):
        qp = np.zeros(arm.plant.num_positions())
        qp[arm.joint_position_indices()] = q
        arm.plant.SetPositions(ctx, qp)
        yield q, arm.plant.CalcRelativeTransform(ctx, arm.frame_B, arm.frame_E).GetAsMatrix4()


def test_a_shoulder_ahead_of_the_yaw_axis_is_a1_and_drake_agrees(tmp_path):
    """The SO-101's shoulder axis lies 30 mm ahead of its yaw axis: a_1 = 0.03 m, the DH
    forward kinematics against Drake's of the URDF, and the closed form's IK returns to
    the tool point of every configuration."""
    urdf = URDF.replace(
        '<origin xyz="0 0 0.023" rpy="1.5707963267948966 0 0"/>',
        '<origin xyz="0.0304 0 0.023" rpy="1.5707963267948966 0 0"/>',
    )
    params = load_robot_params(robot_files(tmp_path, urdf, dh=False))
    assert params.dh.a == (0.0304, 0.1004, 0.170, 0.095) and params.dh.l0 == 0.0304
    kin = ArmKinematics.from_params(params)
    worst_fk = worst_ik = 0.0
    for q, X_BE in drake_fk(params, 8):
        worst_fk = max(worst_fk, np.abs(X_BE - kin.fk(q)).max())
        p = kin.tool_point(q)
        worst_fk = max(worst_fk, np.abs(p - kin.X_BT(q)[:3, 3]).max())
        for s in kin.ik_all(p, kin.pitch(q)):
            worst_ik = max(worst_ik, np.abs(kin.tool_point(s.q) - p).max())
    assert worst_fk < POSITION_TOL_M and worst_ik < POSITION_TOL_M


BAD_URDFS = [
    (
        URDF.replace('<joint name="tool_mount" type="fixed">', '<joint name="tool_mount" type="prismatic">'),
        "tool_mount",
        "not one of the arm's joints",
    ),
    (
        URDF.replace('<joint name="elbow" type="revolute">', '<joint name="elbow" type="prismatic">'),
        "elbow",
        "must be revolute",
    ),
    (
        URDF.replace(
            '<child link="link4"/>\n    <origin xyz="0.170 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>',
            '<child link="link4"/>\n    <origin xyz="0.170 0 0" rpy="0 0 0"/>\n    <axis xyz="0 0.001 1"/>',
        ),
        "wrist",
        "must be parallel",
    ),
    (
        URDF.replace(
            '<origin xyz="0 0 0.023" rpy="1.5707963267948966 0 0"/>',
            '<origin xyz="0 0.01 0.023" rpy="1.5707963267948966 0 0"/>',
        ),
        "shoulder",
        "must cross it or lie straight ahead of it",
    ),
]


@pytest.mark.parametrize(("urdf", "joint", "why"), BAD_URDFS, ids=[b[1] + ": " + b[2] for b in BAD_URDFS])
def test_an_arm_the_ik_cannot_solve_is_refused_naming_the_joint(tmp_path, urdf, joint, why):
    assert urdf != URDF
    r = run_pegbot("model", "--params", robot_files(tmp_path, urdf, dh=False))
    lines = [x for x in r.stderr.strip().splitlines() if not x.startswith("INFO:drake")]
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert f"'{joint}'" in lines[0] and why in lines[0], lines[0]


def test_a_missing_tool_frame_is_refused(tmp_path):
    r = run_pegbot("model", "--params", robot_files(tmp_path, tool="tip"))
    assert r.returncode == 2 and "'tip'" in r.stderr and len(r.stderr.strip().splitlines()) == 1


def test_a_table_that_disagrees_with_the_urdf_is_refused_naming_the_row(tmp_path):
    """The issue's example: [arm.dh] a changed, the URDF left as it was."""
    r = run_pegbot(
        "plan",
        "--hole",
        "0",
        "-0.25",
        "0.05",
        "--params",
        robot_files(tmp_path, a="[0, 0.120, 0.150, 0.095]"),
    )
    assert r.returncode == 2, r.stderr
    assert "arm.dh.a" in r.stderr and "row 2 is 0.12 m" in r.stderr and "0.1004 m" in r.stderr


def test_model_reports_the_table_in_force_and_its_source(tmp_path):
    r = run_pegbot("model", "--params", robot_files(tmp_path, dh=False), "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["dh"] == {
        "alpha": [np.pi / 2, 0.0, 0.0, 0.0],
        "a": [0.0, 0.1004, 0.17, 0.095],
        "d": [0.023, 0.0, 0.0, 0.0],
    }
    assert data["dh_source"].startswith("arm.urdf")


ROLL_URDF = URDF.replace(
    """  <joint name="tool_mount" type="fixed">
    <parent link="link4"/>""",
    """  <joint name="roll" type="revolute">
    <parent link="link4"/>
    <child link="roll_link"/>
    <origin xyz="0.05 0 0" rpy="0 0 0"/>
    <axis xyz="1 0 0"/>
    <limit lower="-3.0" upper="3.0" effort="1.0" velocity="5.0"/>
  </joint>
  <link name="roll_link"/>
  <joint name="tool_mount" type="fixed">
    <parent link="roll_link"/>""",
).replace(
    '<origin xyz="0.095 0 0" rpy="0 0 0"/>\n  </joint>\n\n  <link name="tool"/>',
    '<origin xyz="0.045 0 0" rpy="0 0 0"/>\n  </joint>\n\n  <link name="tool"/>',
)


def held_robot(tmp_path, held: str):
    text = robot_files(tmp_path, ROLL_URDF).read_text()
    text = text.replace('tool_frame = "tool"', f'tool_frame = "tool"\nheld = {held}')
    (tmp_path / "robot.toml").write_text(text)
    return tmp_path / "robot.toml"


def test_a_held_roll_joint_is_fixed_at_its_angle(tmp_path, params, rng):
    """A roll joint before the tool, held at 0 (robot.toml's [arm] held): the packaged DH
    table, and Drake's plant of the arm has the four joints alone with the same FK."""
    assert ROLL_URDF.count('name="roll"') == 1 and '<origin xyz="0.045 0 0"' in ROLL_URDF
    held = load_robot_params(held_robot(tmp_path, "{ roll = 0.0 }"))
    assert held.held_joints == {"roll": 0.0}
    assert held.dh.a == pytest.approx(params.dh.a, abs=1e-15) and held.dh.d == params.dh.d
    arm = build_arm_plant(held)
    assert arm.plant.num_positions() == 4
    ctx = arm.plant.CreateDefaultContext()
    kin = ArmKinematics.from_params(params)
    for q in rng.uniform(params.limits.lower, params.limits.upper, (20, 4)):
        arm.plant.SetPositions(ctx, q)
        X_BE = arm.plant.CalcRelativeTransform(ctx, arm.frame_B, arm.frame_E).GetAsMatrix4()
        assert np.abs(X_BE - kin.fk(q)).max() < POSITION_TOL_M


@pytest.mark.parametrize(
    ("held", "why"),
    [
        (None, "'roll' (revolute) lies between 'base_link' and 'tool'"),
        ("{ roll = 3.5 }", "arm.held.roll': 3.5 rad lies outside its URDF limits"),
        ("{ wrist = 0.0 }", "arm.held.wrist': is one of arm.joint_names"),
        ("{ twist = 0.0 }", "arm.held.twist': no joint named 'twist'"),
    ],
)
def test_a_held_joint_the_model_cannot_hold_is_refused_in_one_line(tmp_path, held, why):
    path = robot_files(tmp_path, ROLL_URDF) if held is None else held_robot(tmp_path, held)
    r = run_pegbot("model", "--params", path)
    lines = [x for x in r.stderr.strip().splitlines() if not x.startswith("INFO:drake")]
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert why in lines[0], lines[0]
