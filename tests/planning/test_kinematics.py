"""Forward and inverse kinematics: closed forms, every branch, failures."""

import math

import numpy as np
import pytest

from pegbot.planning.exceptions import InvalidInputError, OutsideJointLimitsError, UnreachableError
from pegbot.planning.kinematics import BRANCHES, ArmKinematics

ANGLE_TOL_RAD = 1e-8
POS_TOL_M = 1e-9


def _angle_diff(a, b):
    return np.abs(np.angle(np.exp(1j * (np.asarray(a) - np.asarray(b)))))


def test_fk_matches_spec_closed_form(kin, rng):
    Q = rng.uniform(-np.pi, np.pi, (500, 4))
    l1, l2, l3, l4 = 0.023, 0.1004, 0.170, 0.095
    r = l2 * np.cos(Q[:, 1]) + l3 * np.cos(Q[:, 1] + Q[:, 2]) + l4 * np.cos(Q.sum(1) - Q[:, 0])
    z = l1 + l2 * np.sin(Q[:, 1]) + l3 * np.sin(Q[:, 1] + Q[:, 2]) + l4 * np.sin(Q.sum(1) - Q[:, 0])
    expect = np.stack([r * np.cos(Q[:, 0]), r * np.sin(Q[:, 0]), z], axis=1)
    np.testing.assert_allclose(kin.fk(Q)[:, :3, 3], expect, atol=POS_TOL_M)
    np.testing.assert_allclose(kin.tool_point(Q), expect, atol=POS_TOL_M)
    # the tool always points radially
    np.testing.assert_allclose(kin.fk(Q)[:, :3, 0], kin.tool_direction(Q), atol=1e-12)


def test_single_and_batched_fk_agree(kin, rng):
    Q = rng.uniform(-np.pi, np.pi, (20, 4))
    batch = kin.fk(Q)
    for q, X in zip(Q, batch, strict=True):
        np.testing.assert_allclose(kin.fk(q), X, atol=1e-15)


def test_ik_of_fk_returns_q_for_every_branch(kin, rng):
    Q = rng.uniform(-np.pi, np.pi, (4000, 4))
    P, phi = kin.tool_point(Q), kin.pitch(Q)
    q, real, within, miss = kin.ik_batch(P, phi)
    assert real.any(axis=1).all()
    d = np.max(np.nan_to_num(_angle_diff(q, Q[:, None, :]), nan=np.inf), axis=-1)
    found = np.min(d, axis=1)
    assert found.max() < ANGLE_TOL_RAD
    # every branch occurs, including wrists behind the base axis (front reach, r_w < 0)
    hits = np.argmin(d, axis=1)
    assert set(hits) == {0, 1, 2, 3}
    rw = kin.dh.l2 * np.cos(Q[:, 1]) + kin.dh.l3 * np.cos(Q[:, 1] + Q[:, 2])
    behind = (rw < 0) & (hits < 2)
    assert behind.sum() > 100
    assert np.all(found[behind] < ANGLE_TOL_RAD)
    # every returned real solution reproduces the target
    for b in range(4):
        ok = real[:, b]
        np.testing.assert_allclose(kin.tool_point(q[ok, b]), P[ok], atol=POS_TOL_M)
        np.testing.assert_allclose(_angle_diff(kin.pitch(q[ok, b]), phi[ok]), 0, atol=ANGLE_TOL_RAD)


def test_seed_counterexample_wrist_behind_axis(kin):
    """X, Y, Z = 50, 0, 200 mm with phi = 0: the seed's sqrt(A^2+B^2) gets this wrong."""
    p = np.array([0.05, 0.0, 0.2])
    sols = kin.ik_all(p, 0.0)
    assert len(sols) == 4
    for s in sols:
        np.testing.assert_allclose(kin.tool_point(s.q), p, atol=POS_TOL_M)
    # the seed's formula puts the wrist at +|r|, which lands elsewhere
    l1, l2, l3, l4 = 0.023, 0.1004, 0.170, 0.095
    A, C = 0.05 - l4, 0.2 - l1
    t3 = math.acos((A * A + C * C - l2 * l2 - l3 * l3) / (2 * l2 * l3))
    t2 = math.atan2(C, math.sqrt(A * A)) - math.atan2(l3 * math.sin(t3), l2 + l3 * math.cos(t3))
    seed_q = np.array([0.0, t2, t3, -t2 - t3])
    assert np.linalg.norm(kin.tool_point(seed_q) - p) > 0.05


def test_chooses_nearest_within_limits(kin, params, rng):
    lo, hi = params.limits.lower, params.limits.upper
    for _ in range(200):
        q0 = rng.uniform(lo, hi)
        res = kin.ik(kin.tool_point(q0), kin.pitch(q0), q_near=q0)
        assert params.limits.contains(res.q)
        assert np.linalg.norm(res.q - q0) < 1e-7


def test_free_pitch_maximises_margin(kin, params):
    p = np.array([0.0, -0.25, 0.05])
    res = kin.ik_free_pitch(p)
    np.testing.assert_allclose(kin.tool_point(res.q), p, atol=POS_TOL_M)
    best = params.limits.margin(res.q)
    for phi in np.linspace(-np.pi / 2, np.pi / 2, 91):
        try:
            other = kin.ik(p, phi)
        except (UnreachableError, OutsideJointLimitsError):
            continue
        assert params.limits.margin(other.q) <= best + 1e-6


def test_unreachable_reports_miss(kin):
    with pytest.raises(UnreachableError) as info:
        kin.ik([1.0, 0.0, 0.023], 0.0)
    # wrist at 0.905 m (front) or 1.095 m (back); reach l2 + l3 = 0.2704 m
    assert info.value.miss_m == pytest.approx(1.0 - 0.095 - 0.2704, abs=1e-12)


def test_inside_inner_radius_is_unreachable(kin):
    with pytest.raises(UnreachableError) as info:
        kin.ik([0.0, 0.0, 0.148], math.pi / 2)  # wrist 30 mm above the shoulder, both reaches
    assert info.value.miss_m == pytest.approx(0.170 - 0.1004 - 0.030, abs=1e-12)


def test_out_of_limits(kin):
    # on the left (yaw travel is [-pi, 0]) and too far for the reach through the back
    with pytest.raises(OutsideJointLimitsError) as info:
        kin.ik([0.0, 0.2, 0.05], 0.0)
    assert info.value.excess_rad > 0
    assert all(not s.within_limits for s in info.value.solutions)


@pytest.mark.parametrize("bad", [[np.nan, 0, 0], [0, np.inf, 0], [0, 0]])
def test_bad_input(kin, bad):
    with pytest.raises(InvalidInputError):
        kin.ik(bad, 0.0)
    with pytest.raises(InvalidInputError):
        kin.fk([0, np.nan, 0, 0])


def test_jacobian_matches_finite_differences(kin, rng):
    h = 1e-6
    for _ in range(50):
        q = rng.uniform(-np.pi, np.pi, 4)
        J = kin.jacobian(q)
        for i in range(4):
            dq = np.zeros(4)
            dq[i] = h
            dp = (kin.X_BT(q + dq)[:3, 3] - kin.X_BT(q - dq)[:3, 3]) / (2 * h)
            np.testing.assert_allclose(J[3:, i], dp, atol=1e-8)


def test_tool_offset_is_honoured(params, rng):
    k = ArmKinematics(params.dh, params.limits, p_ET=(0.01, -0.005))
    Q = rng.uniform(-np.pi, np.pi, (300, 4))
    P = k.tool_point(Q)
    np.testing.assert_allclose(P, k.X_BT(Q)[:, :3, 3], atol=POS_TOL_M)
    q, real, _, _ = k.ik_batch(P, k.pitch(Q))
    d = np.min(np.max(np.nan_to_num(_angle_diff(q, Q[:, None]), nan=np.inf), axis=-1), axis=1)
    assert d.max() < ANGLE_TOL_RAD


def test_branch_names():
    assert BRANCHES == ("front-elbow-down", "front-elbow-up", "back-elbow-down", "back-elbow-up")


def test_the_single_call_path_chooses_what_ik_chooses(kin, params, rng):
    """ik_nearest against ik(..., q_near): the same solution to the last bit (they share one
    closed form), over targets from random configurations and random nearby starts."""
    lo, hi = params.limits.lower, params.limits.upper
    for q in rng.uniform(lo, hi, (500, 4)):
        p, phi = kin.tool_point(q), float(kin.pitch(q))
        q_near = np.clip(q + rng.normal(0.0, 0.5, 4), lo, hi)
        want = kin.ik(p, phi, q_near).q
        got = np.array(kin.ik_nearest(p, phi, q_near))
        np.testing.assert_array_equal(got, want)
        np.testing.assert_allclose(kin.tool_point(got), p, atol=POS_TOL_M)


ANGLE_ROUNDING_RAD = 1e-12  # numpy's and math's atan2 and hypot round differently


def test_the_batched_path_solves_what_the_single_path_solves(kin, params, rng):
    """ik_batch against ik_all target by target: the same branches and limit flags, the
    angles to numpy's and math's rounding; the per-reach miss 0 where a reach solves."""
    Q = rng.uniform(params.limits.lower, params.limits.upper, (300, 4))
    P, phi = kin.tool_point(Q), kin.pitch(Q)
    q, real, within, miss = kin.ik_batch(P, phi)
    for i in range(len(Q)):
        single = {s.branch: s for s in kin.ik_all(P[i], phi[i])}
        assert set(single) == {b for j, b in enumerate(BRANCHES) if real[i, j]}
        for j, b in enumerate(BRANCHES):
            if b in single:
                np.testing.assert_allclose(q[i, j], single[b].q, rtol=0, atol=ANGLE_ROUNDING_RAD)
                assert within[i, j] == single[b].within_limits
        assert np.array_equal(miss[i] == 0.0, real[i, ::2])


def test_the_single_call_path_raises_as_ik_does(kin, params):
    with pytest.raises(UnreachableError) as info:
        kin.ik_nearest([1.0, 0.0, 0.023], 0.0, params.home_q)
    assert info.value.miss_m == pytest.approx(1.0 - 0.095 - 0.2704, abs=1e-12)
    with pytest.raises(OutsideJointLimitsError):
        kin.ik_nearest([0.0, 0.2, 0.05], 0.0, params.home_q)
