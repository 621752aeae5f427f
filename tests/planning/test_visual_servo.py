"""The visual servo's laws, checked on the model alone (no simulator)."""

import numpy as np
import pytest

from pegbot.perception.peg import camera_offset_from_peg, predicted_peg_top
from pegbot.planning.visual_servo import (
    AxisSample,
    VisualServo,
    interaction_matrix,
    learned_insertion_line,
    seen_hole_B,
    sideways_miss_m,
)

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


# The learned line's end lands this near the hole's true axis point at depth (what is left
# is the true path's curvature over the extrapolated 29 mm); the model's own straight line,
# with a 2 degree wrist offset, misses it by about depth * offset.
LEARNED_END_TOL_M = 6e-4
DEPTH_M = 0.025


def test_insertion_line_learned_from_the_approach_follows_the_true_axis(params, kin, rng):
    from pegbot.planning.insertion import InsertionPlanner

    planner = InsertionPlanner(params)
    errs = {}
    for _ in range(20):
        delta = rng.uniform(-0.035, 0.035, 4)  # the servos' true horn offsets (rad)
        delta[3] = 0.035 * rng.choice([-1.0, 1.0])
        yaw, r, z = rng.uniform(-1.8, -1.3), rng.uniform(0.23, 0.27), rng.uniform(0.04, 0.11)
        d = np.array([np.cos(yaw), np.sin(yaw), 0.0])
        p_B = np.array([r * np.cos(yaw), r * np.sin(yaw), z])
        samples = []
        q = params.home_q
        for s in np.linspace(0.04, 0.004, 30):  # a servo that held the true tool on the axis
            q = kin.ik(p_B - s * d, 0.0, q + delta).q - delta
            X_BE_true = kin.fk(q + delta)
            R, p = X_BE_true[:3, :3], X_BE_true[:3, 3]
            samples.append(AxisSample(q, R.T @ (p_B - p), R.T @ d))
        line = learned_insertion_line(kin, samples, q, DEPTH_M)
        assert line is not None and line.rms_m < 1e-4
        goal_true = p_B + DEPTH_M * d
        learned = planner.plan_line_from(
            q, line.length_m, DEPTH_M, params.home_q, direction_B=line.direction_B
        )
        model = planner.plan_line_from(q, 0.004 + DEPTH_M, DEPTH_M, params.home_q)
        for plan in (learned, model):
            dwell = next(ph for ph in plan.phases if ph.name == "dwell")
            q_end = plan.evaluate(dwell.t_start)
            err = float(np.linalg.norm(kin.tool_point(q_end + delta) - goal_true))
            errs.setdefault(plan is learned, []).append(err)
    assert max(errs[True]) < LEARNED_END_TOL_M
    assert np.median(errs[True]) < 0.5 * np.median(errs[False]), errs


def test_the_hole_is_seen_where_it_is_with_a_true_model(params, kin, rng):
    """With the model true, the hole carried into B from one sighting (`seen_hole_B`) and
    the axis fitted over the approach's samples (the yaw free) are the hole itself."""
    yaw, r, z = -1.5, 0.25, 0.08
    d = np.array([np.cos(yaw + 0.05), np.sin(yaw + 0.05), 0.02])
    d /= np.linalg.norm(d)
    p_B = np.array([r * np.cos(yaw), r * np.sin(yaw), z])
    samples, q = [], params.home_q
    for s in np.linspace(0.04, 0.004, 30):
        q = kin.ik(p_B - s * d, 0.0, q).q
        X = kin.fk(q)
        p_E, n_E = X[:3, :3].T @ (p_B - X[:3, 3]), X[:3, :3].T @ d
        mouth, axis = seen_hole_B(kin, q, p_E, n_E)
        np.testing.assert_allclose(mouth, p_B, atol=1e-12)
        np.testing.assert_allclose(axis, d, atol=1e-12)
        samples.append(AxisSample(q, p_E, n_E))
    free = learned_insertion_line(kin, samples, q, DEPTH_M, max_turn_rad=0.3, hold_yaw=False)
    assert free is not None
    np.testing.assert_allclose(free.mouth_B, p_B, atol=1e-9)
    np.testing.assert_allclose(free.axis_B, d, atol=1e-9)
    # holding the yaw, the seen axis is the fit's in the pitch plane, beside it by the miss given
    held = learned_insertion_line(kin, samples, q, DEPTH_M, max_turn_rad=0.3, miss_m=4e-4)
    start = kin.tool_point(q)
    h = np.array([-start[1], start[0], 0.0]) / np.hypot(start[0], start[1])
    assert abs(held.axis_B @ h) < 1e-12 and (held.mouth_B - start) @ h == pytest.approx(4e-4, abs=1e-12)
    in_plane = lambda v: v - (v @ h) * h  # noqa: E731
    np.testing.assert_allclose(in_plane(held.mouth_B - start), in_plane(free.mouth_B - start), atol=1e-12)
    np.testing.assert_allclose(held.axis_B, in_plane(d) / np.linalg.norm(in_plane(d)), atol=1e-9)


def test_too_few_or_scattered_samples_fall_back_to_the_tool_axis(kin, params):
    q = params.home_q
    X = kin.fk(q)
    sample = AxisSample(q, X[:3, :3].T @ np.array([0.0, -0.25, 0.05]), np.array([1.0, 0.0, 0.0]))
    assert learned_insertion_line(kin, [sample] * 3, q, DEPTH_M) is None  # too few
    assert learned_insertion_line(kin, [sample] * 20, q, DEPTH_M) is None  # no span of standoffs


def test_learned_line_holds_the_yaw_and_follows_the_pitch_plane(params, kin, rng):
    """Sideways scatter in what the camera saw (1 mm across, in the horizontal) is not
    extrapolated into the hole: the line stays in the vertical plane through the yaw axis
    and the tool, while its part in that plane is the fit's, as without `hold_yaw`."""
    delta = np.array([0.0, 0.02, -0.02, 0.035])
    yaw, r, z = -1.5, 0.25, 0.08
    d = np.array([np.cos(yaw), np.sin(yaw), 0.0])
    side = np.array([-np.sin(yaw), np.cos(yaw), 0.0])
    p_B = np.array([r * np.cos(yaw), r * np.sin(yaw), z])
    samples, q = [], params.home_q
    for s in np.linspace(0.04, 0.004, 30):
        q = kin.ik(p_B - s * d, 0.0, q + delta).q - delta
        X = kin.fk(q + delta)
        seen = p_B + rng.uniform(-0.001, 0.001) * side  # the mouth, seen sideways off
        samples.append(AxisSample(q, X[:3, :3].T @ (seen - X[:3, 3]), X[:3, :3].T @ d))
    held = learned_insertion_line(kin, samples, q, DEPTH_M, max_rms_m=0.002)
    free = learned_insertion_line(kin, samples, q, DEPTH_M, max_rms_m=0.002, hold_yaw=False)
    assert held is not None and free is not None
    start = kin.tool_point(q)
    h = np.array([-start[1], start[0], 0.0]) / np.hypot(start[0], start[1])
    assert abs(held.direction_B @ h) < 1e-12 and abs((held.end_B - start) @ h) < 1e-12
    # in the pitch plane both lines end at the same point
    np.testing.assert_allclose(
        held.end_B - (held.end_B @ h) * h, free.end_B - (free.end_B @ h) * h, atol=1e-12
    )


def test_sideways_miss_is_the_axis_beside_the_tool_at_depth(params, kin, rng):
    depth = 0.025
    for _ in range(20):
        q = params.home_q + rng.uniform(-0.2, 0.2, 4)
        X_BE = kin.fk(q)
        tip, u = kin.tool_point(q), kin.tool_direction(q)
        left = np.array([-np.sin(q[0]), np.cos(q[0]), 0.0])  # horizontal, to the tool's left
        up = np.cross(u, left)
        beside, above, turn = rng.uniform(-0.003, 0.003, 3) * [1, 1, 10]
        mouth = tip + 0.04 * u + beside * left + above * up
        axis = u + turn * left
        axis /= np.linalg.norm(axis)
        # independently, in B: how far the axis at that depth lies to the tool's left
        expected = (mouth + depth * axis - tip) @ left
        R, p = X_BE[:3, :3], X_BE[:3, 3]
        miss = sideways_miss_m(q, kin, R.T @ (mouth - p), R.T @ axis, depth)
        assert miss == pytest.approx(expected, abs=1e-12)
        assert np.sign(miss) == np.sign(beside + depth * turn) or abs(beside + depth * turn) < 1e-4


def test_a_held_yaw_leaves_the_sideways_error_to_the_car(params, kin):
    X_EC = params.camera.X_EC
    servo = VisualServo(kin, X_EC, params.camera.intrinsics, params.velocity_limits())
    q = params.home_q.copy()
    tip, u = kin.tool_point(q), kin.tool_direction(q)
    left = np.array([-np.sin(q[0]), np.cos(q[0]), 0.0])
    p_B = tip + STANDOFF_M * u + 0.002 * left + 0.002 * np.cross(u, left)
    p_C, n_C = _hole_seen(kin, q, X_EC, p_B, u)
    free, held = servo.step(q, p_C, n_C, STANDOFF_M), servo.step(q, p_C, n_C, STANDOFF_M, hold_yaw=True)
    assert free.qd[0] != 0.0 and held.qd[0] == 0.0
    assert np.any(held.qd[1:] != 0.0)  # the pitch joints still take the error above the axis
