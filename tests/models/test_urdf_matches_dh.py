"""The URDF and the DH table describe the same arm (Drake FK against DH FK)."""

import numpy as np
from pydrake.multibody.tree import JointIndex

from pegbot.models.plant import build_arm_plant

POSITION_TOL_M = 1e-9
ROTATION_TOL = 1e-9
N_CONFIGS = 1000


def test_drake_fk_equals_dh_fk(params, kin, rng):
    arm = build_arm_plant(params)
    plant = arm.plant
    ctx = plant.CreateDefaultContext()
    idx = arm.joint_position_indices()
    Q = rng.uniform(params.limits.lower, params.limits.upper, (N_CONFIGS, 4))
    X_dh = kin.fk(Q)
    worst_p = worst_R = 0.0
    for q, X in zip(Q, X_dh, strict=True):
        qp = np.zeros(plant.num_positions())
        qp[idx] = q
        plant.SetPositions(ctx, qp)
        X_BE = plant.CalcRelativeTransform(ctx, arm.frame_B, arm.frame_E).GetAsMatrix4()
        worst_p = max(worst_p, np.abs(X_BE[:3, 3] - X[:3, 3]).max())
        worst_R = max(worst_R, np.abs(X_BE[:3, :3] - X[:3, :3]).max())
    assert worst_p < POSITION_TOL_M
    assert worst_R < ROTATION_TOL


def test_urdf_limits_fit_180_degree_servos(params):
    span = params.limits.upper - params.limits.lower
    assert np.all(span <= np.pi + 1e-12)
    assert np.all(params.limits.effort == 1.08)


def test_joints_are_yaw_then_three_parallel_pitches(params):
    arm = build_arm_plant(params)
    plant = arm.plant
    names = [plant.get_joint(JointIndex(i)).name() for i in range(plant.num_joints())]
    for n in params.joint_names:
        assert n in names
    ctx = plant.CreateDefaultContext()
    axes = []
    for n in params.joint_names:
        j = plant.GetJointByName(n)
        R_WF = j.frame_on_child().CalcPoseInWorld(ctx).rotation().matrix()
        axes.append(R_WF @ j.revolute_axis())
    np.testing.assert_allclose(axes[0], [0, 0, 1], atol=1e-12)
    for a in axes[1:]:
        assert abs(a @ axes[0]) < 1e-12
        np.testing.assert_allclose(np.abs(a @ axes[1]), 1.0, atol=1e-12)


def test_car_carries_arm_at_mount(params):
    arm = build_arm_plant(params, with_car=True)
    plant = arm.plant
    ctx = plant.CreateDefaultContext()
    X_WB = arm.frame_B.CalcPoseInWorld(ctx)
    np.testing.assert_allclose(X_WB.translation(), params.p_CarB, atol=1e-12)
