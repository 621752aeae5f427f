"""The SO-101 arm's URDF (LeKiwi's arm, models/robots/lekiwi/so101.urdf): the DH table read
from it with the wrist roll and the jaw held, Drake's forward kinematics of it against
the closed form's, and the closed form's inverse against Drake's numerical IK."""

import dataclasses
import math

import numpy as np
import pytest

from pegbot.models.params import ROBOTS_DIR, DHParameters, ToolSpec, read_joint_limits
from pegbot.models.plant import build_arm_plant
from pegbot.models.urdf_arm import dh_from_urdf
from pegbot.planning.exceptions import UnreachableError
from pegbot.planning.kinematics import ArmKinematics
from pegbot.planning.numerical_ik import NumericalIK

URDF = ROBOTS_DIR / "lekiwi" / "so101.urdf"
JOINTS = ("shoulder_pan", "shoulder_lift", "elbow_flex", "wrist_flex")
HELD = {"wrist_roll": 0.0, "gripper": 0.0}
P_ET = (0.0, -0.0079)  # the peg's tip below the roll axis (m)
FK_TOL_M = 1e-12
IK_TOL_M = 1e-6
IK_TOL_RAD = 1e-6
N_POSES = 1000


@pytest.fixture(scope="module")
def so101(params):
    """RobotParams of an SO-101 (the packaged robot's other parts): its URDF, joints, DH
    table and limits, the roll and the jaw held."""
    table = dh_from_urdf(URDF, "base_link", JOINTS, "tool", HELD)
    return dataclasses.replace(
        params,
        arm_urdf=URDF,
        joint_names=JOINTS,
        base_frame="base_link",
        tool_frame="tool",
        dh=DHParameters(**table),
        limits=read_joint_limits(URDF, JOINTS),
        held_joints=HELD,
        tool=ToolSpec(p_ET=P_ET, peg_radius_m=0.004, peg_length_m=0.05),
        uncalibrated=None,
        calibration_file=None,
    )


def test_the_urdf_gives_the_so101s_table(so101):
    """The CAD's figures: the shoulder 30.4 mm ahead of the pan axis and 116.6 mm up, the
    bent upper arm's 112.57 and 28 mm, the forearm's 134.9 and 5.2 mm, the roll axis 61.1 mm
    on and the peg's tip 128.1 mm beyond it."""
    dh = so101.dh
    assert dh.alpha == pytest.approx((math.pi / 2, 0, 0, 0), abs=1e-12)
    assert dh.a == pytest.approx(
        (0.0304, math.hypot(0.11257, 0.028), math.hypot(0.1349, 0.0052), 0.1892), abs=1e-6
    )
    assert dh.d == pytest.approx((0.1166, 0, 0, 0), abs=1e-12)


def test_drakes_fk_of_the_urdf_is_the_closed_form(so101, rng):
    kin = ArmKinematics.from_params(so101)
    arm = build_arm_plant(so101)
    plant = arm.plant
    assert plant.num_positions() == 4  # the roll and the jaw fixed at their held angles
    ctx = plant.CreateDefaultContext()
    worst = 0.0
    for q in rng.uniform(so101.limits.lower, so101.limits.upper, (300, 4)):
        plant.SetPositions(ctx, q)
        X_BE = plant.CalcRelativeTransform(ctx, arm.frame_B, arm.frame_E).GetAsMatrix4()
        worst = max(worst, np.abs(X_BE - kin.fk(q)).max())
        p_BT = X_BE[:3, :3] @ np.array([*P_ET, 0.0]) + X_BE[:3, 3]
        worst = max(worst, np.abs(p_BT - kin.tool_point(q)).max())
    assert worst < FK_TOL_M


def closed_form_solutions(kin, p_BT, d_B) -> list[np.ndarray]:
    """Every solution within the limits (rad) that puts the tool point at p_BT (m) with its
    axis along d_B: the closed form's for the pitch phi and for pi - phi with the yaw turned
    half a turn (the SO-101's shoulder lifts past the vertical: both give the axis)."""
    phi = math.asin(float(np.clip(d_B[2], -1.0, 1.0)))
    out = []
    for pitch in (phi, math.pi - phi):
        try:
            solutions = kin.ik_all(p_BT, pitch)
        except UnreachableError:
            continue
        out += [s.q for s in solutions if s.within_limits and kin.tool_direction(s.q) @ d_B > 1 - 1e-12]
    return out


def test_the_closed_form_and_drakes_numerical_ik_agree_on_1000_poses(so101):
    """Poses drawn in the joints' limits: Drake's IK from the limits' middle reaches each
    within IK_TOL_M, on one of the closed form's solutions within IK_TOL_RAD."""
    kin = ArmKinematics.from_params(so101)
    ik = NumericalIK(so101, seed=3)
    rng = np.random.default_rng(101)
    worst_m = worst_rad = 0.0
    for q in rng.uniform(so101.limits.lower, so101.limits.upper, (N_POSES, 4)):
        p, d = kin.tool_point(q), kin.tool_direction(q)
        solutions = closed_form_solutions(kin, p, d)
        assert min(np.abs(s - q).max() for s in solutions) < 1e-9  # the closed form has it
        q_drake = ik.solve(p, d)
        worst_m = max(worst_m, np.linalg.norm(kin.tool_point(q_drake) - p))
        worst_rad = max(worst_rad, min(np.abs(s - q_drake).max() for s in solutions))
    assert worst_m < IK_TOL_M and worst_rad < IK_TOL_RAD
