"""The visual servo's laws, checked on the model alone (no simulator)."""

import numpy as np
import pytest

from perception.peg import camera_offset_from_peg, predicted_peg_top
from planning.visual_servo import VisualServo, interaction_matrix

STANDOFF_M = 0.04


def test_interaction_matrix_matches_finite_differences(rng):
    for _ in range(20):
        P = np.array([rng.uniform(-0.05, 0.05), rng.uniform(-0.05, 0.05), rng.uniform(0.1, 0.4)])
        x, y = P[:2] / P[2]
        L = interaction_matrix(x, y, P[2])
        h = 1e-7
        for k in range(6):
            twist = np.zeros(6)
            twist[k] = 1.0
            v, w = twist[:3], twist[3:]
            Pd = P + h * (-v - np.cross(w, P))  # a static point seen from a moving camera
            s1 = Pd[:2] / Pd[2]
            np.testing.assert_allclose((s1 - [x, y]) / h, L[:, k], rtol=1e-4, atol=1e-6)


def _hole_seen(kin, q, X_EC, p_B, n_B):
    X_BC = kin.fk(q) @ X_EC
    R = X_BC[:3, :3]
    return R.T @ (p_B - X_BC[:3, 3]), R.T @ n_B


@pytest.mark.parametrize("mode", ["pbvs", "ibvs"])
def test_servo_converges_on_the_model_within_the_limits(params, kin, mode, rng):
    X_EC = params.camera.X_EC
    servo = VisualServo(kin, X_EC, params.camera.intrinsics, params.velocity_limits(), mode)
    lo, hi = params.limits.lower, params.limits.upper
    for _ in range(4):
        # a hole in the workspace, its axis through the yaw axis; start 3 mm and 0.02 rad off
        yaw, r, z = rng.uniform(-1.9, -1.2), rng.uniform(0.23, 0.27), rng.uniform(0.03, 0.12)
        d = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        p_B = np.array([r * np.cos(yaw), r * np.sin(yaw), z])
        q = kin.ik(p_B - STANDOFF_M * d + rng.uniform(-0.003, 0.003, 3), 0.02, params.home_q).q
        dt = 1 / 30
        for _ in range(150):
            p_C, n_C = _hole_seen(kin, q, X_EC, p_B, d)
            step = servo.step(q, p_C, n_C, STANDOFF_M)
            if step.converged:
                break
            assert np.all(np.abs(step.qd) <= params.velocity_limits() + 1e-9)
            q = np.clip(q + step.qd * dt, lo, hi)
        assert step.converged, (mode, step.position_error_m, step.angle_error_rad)
        # independently: the hole's mouth lies on the tool's axis, about the standoff ahead
        tip, u = kin.tool_point(q), kin.tool_direction(q)
        assert np.linalg.norm(np.cross(p_B - tip, u)) < servo.gains.lateral_tol_m
        assert abs((p_B - tip) @ u - STANDOFF_M) < servo.gains.axial_tol_m
        assert np.arccos(np.clip(u @ d, -1, 1)) < servo.gains.angle_tol_rad


def test_camera_offset_is_read_off_the_peg(params):
    intr, X_EC = params.camera.intrinsics, params.camera.X_EC
    for delta in ([0.003, -0.002, 0.0], [-0.0025, 0.003, 0.0]):
        X_true = X_EC.copy()
        X_true[:3, 3] += X_EC[:3, :3] @ np.array(delta)
        seen, _ = predicted_peg_top(X_true, intr, params.tool.peg_radius_m)
        est = camera_offset_from_peg(seen, X_EC, intr, params.tool.peg_radius_m)
        np.testing.assert_allclose(est[:2], delta[:2], atol=1.5e-4)


def test_mode_is_checked(params, kin):
    with pytest.raises(ValueError, match="pbvs"):
        VisualServo(kin, params.camera.X_EC, params.camera.intrinsics, params.velocity_limits(), "magic")
