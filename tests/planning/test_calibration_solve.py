"""The arm calibration's solve on views made by its own measurement model (independent of
the simulator): the truth comes back within the noise, what cannot be separated is held,
bad inputs are refused."""

import numpy as np
import pytest

from pegbot.calibration.procedure import calibration_model
from pegbot.models.charuco import CharucoSpec
from pegbot.planning.calibration import (
    _SLICES,
    N_FIXED_PARAMS,
    BoardView,
    matrix_to_rotvec,
    peg_inliers,
    solve,
)
from pegbot.planning.exceptions import CalibrationError

PIXEL_NOISE_PX = 0.2
SIGMAS = 4.0  # an estimate lies within this many of its standard deviations
JOINT_TOL_RAD = np.radians(0.3)  # the standard deviations stay below these
CAMERA_TOL_M = 1e-3
CAMERA_TOL_RAD = np.radians(0.3)


def _truth(model, params, rng, stops=2):
    x = np.zeros(model.n_params)
    x[_SLICES["joint_offsets_rad"]] = rng.uniform(-0.12, 0.12, 4)
    x[_SLICES["camera_offset_m"]] = rng.uniform(-0.005, 0.005, 3)
    x[_SLICES["camera_rotation_rad"]] = rng.uniform(-0.05, 0.05, 3)
    x[_SLICES["pulse_gain"]] = -0.005
    x[_SLICES["half_play_rad"]] = 0.0025
    w, h = CharucoSpec().size_m
    X_CK = np.eye(4)
    X_CK[:3, 3] = [-w / 2, -h / 2, 0.24]
    X_BK = model.kin.fk(params.home_q) @ model.X_EC @ X_CK
    x[_SLICES["board_rotation_rad"]] = matrix_to_rotvec(X_BK[:3, :3])
    x[_SLICES["board_position_m"]] = X_BK[:3, 3]
    if stops > 1:
        x[N_FIXED_PARAMS:] = 0.08
    return x


def _views(model, params, x, rng, n=20, stops=2):
    views = []
    tick_us = params.pca9685.tick_s * 1e6
    while len(views) < n:
        q = params.home_q + rng.uniform(-1, 1, 4) * np.array([0.2, 0.2, 0.3, 0.3])
        stop = len(views) % stops
        pulse = np.array([c.joint_to_pulse_us(q[j]) for j, c in enumerate(params.calibrations)])
        pulse = np.round(pulse / tick_us) * tick_us
        side = np.array([1.0 if len(views) % 2 else -1.0, 1, 1, -1])
        X = model.X_CK(x, np.array([stop]), q[None], pulse[None], 0.0, side[None])
        uv, z = model.project(X[0])
        inside = (uv[:, 0] > 5) & (uv[:, 0] < 635) & (uv[:, 1] > 5) & (uv[:, 1] < 475) & (z > 0.1)
        if inside.sum() < 12:
            continue
        ids = np.flatnonzero(inside)
        obs = uv[ids] + rng.normal(0, PIXEL_NOISE_PX, (len(ids), 2))
        views.append(BoardView(stop, q, pulse, ids, obs, np.zeros(4), side))
    return views


@pytest.fixture
def model(params):
    return calibration_model(params, CharucoSpec())


def test_the_truth_comes_back_within_the_noise(model, params, rng):
    x = _truth(model, params, rng)
    tips = np.repeat(model.peg_tip_C(x)[None], 20, axis=0) + rng.normal(0, 2e-5, (20, 3))
    r = solve(model, _views(model, params, x, rng), tips)
    assert r.residual_px < 2 * PIXEL_NOISE_PX
    for name, tol in (
        ("joint_offsets_rad", JOINT_TOL_RAD),
        ("camera_offset_m", CAMERA_TOL_M),
        ("camera_rotation_rad", CAMERA_TOL_RAD),
    ):
        err = np.abs(getattr(r, name) - x[_SLICES[name]])
        assert np.all(err < SIGMAS * r.std[name]), (name, err, r.std[name])  # the stated precision holds
        assert np.all(r.std[name] < tol), (name, r.std[name])
    assert abs(r.oscillator_scale - 1 / 0.995) < 1e-3
    assert abs(r.car_travel_m[1] - 0.08) < 1e-3
    assert r.held == {} and r.dropped_views == []


def test_without_a_second_stop_or_the_peg_the_inseparable_offsets_are_held(model, params, rng):
    x = _truth(model, params, rng, stops=1)
    one = calibration_model(params, CharucoSpec())
    one.stops, one.n_params = 1, N_FIXED_PARAMS
    r = solve(one, _views(one, params, x[:N_FIXED_PARAMS], rng, stops=1), None)
    assert set(r.held) == {"joint_offsets_rad[0]", "joint_offsets_rad[3]"}
    assert r.joint_offsets_rad[0] == 0.0 and r.joint_offsets_rad[3] == 0.0
    assert r.residual_px < 2 * PIXEL_NOISE_PX  # the board and the mount absorb them


def test_sightings_of_the_peg_far_from_the_others_are_left_out(model, params, rng):
    """A few sightings spoiled (depth from the board behind the peg, centimetres off along
    the optical axis and millimetres across it) must not move the mount: the same result as
    without them, and the result counts them."""
    x = _truth(model, params, rng)
    views = _views(model, params, x, rng)
    tips = np.repeat(model.peg_tip_C(x)[None], 20, axis=0) + rng.normal(0, 2e-5, (20, 3))
    clean = solve(model, views, tips)
    spoiled = tips.copy()
    spoiled[[3, 11, 17]] += [[0.002, 0.004, 0.03], [-0.001, 0.017, 0.1], [0.0, -0.003, -0.02]]
    r = solve(model, views, spoiled)
    assert r.peg_dropped == 3 and clean.peg_dropped == 0
    for name in ("joint_offsets_rad", "camera_offset_m"):
        assert np.allclose(getattr(r, name), getattr(clean, name), atol=0.2 * clean.std[name]), name


def test_the_peg_outlier_test_keeps_sightings_that_agree():
    tips = np.random.default_rng(0).normal([0.004, 0.024, 0.125], [2e-5, 2e-5, 2e-4], (30, 3))
    assert peg_inliers(tips).all()
    tips[7, 1] += 1e-3  # 50 of their standard deviations across the optical axis
    assert np.flatnonzero(~peg_inliers(tips)).tolist() == [7]


def test_a_view_whose_board_pose_cannot_be_found_is_dropped(model, params, rng):
    x = _truth(model, params, rng)
    views = _views(model, params, x, rng)
    v = views[7]
    views[7] = BoardView(
        v.stop, v.q_model, v.pulse_us, v.ids, np.full_like(v.corners_px, np.nan), v.sag_rad, v.approach
    )
    r = solve(model, views, None)
    assert r.dropped_views == [7] and r.views == 19


def test_a_view_that_does_not_fit_is_dropped(model, params, rng):
    x = _truth(model, params, rng)
    views = _views(model, params, x, rng)
    bad = views[5]
    views[5] = BoardView(
        bad.stop,
        bad.q_model + [0, 0.05, 0, 0],
        bad.pulse_us,
        bad.ids,
        bad.corners_px,
        bad.sag_rad,
        bad.approach,
    )
    r = solve(model, views, None)
    assert r.dropped_views == [5]
    assert r.views == 19


def test_too_few_views_or_a_bad_fit_are_refused(model, params, rng):
    x = _truth(model, params, rng)
    views = _views(model, params, x, rng)
    with pytest.raises(CalibrationError) as e:
        solve(model, views[:5], None)
    assert e.value.reason == "views" and e.value.value == 5
    noisy = [
        BoardView(
            v.stop,
            v.q_model,
            v.pulse_us,
            v.ids,
            v.corners_px + rng.normal(0, 2.5, v.corners_px.shape),
            v.sag_rad,
            v.approach,
        )
        for v in views
    ]
    with pytest.raises(CalibrationError) as e:
        solve(model, noisy, None)
    assert e.value.reason == "residual" and e.value.value > e.value.limit


def test_turning_the_wrist_with_its_mount_leaves_every_board_view_as_it_was(model, params, rng):
    """The degeneracy the peg resolves: a wrist offset h with the mount turned back about the
    wrist axis gives the same board pose in the camera at every pose."""
    x = _truth(model, params, rng)
    q = params.home_q + rng.uniform(-0.2, 0.2, (10, 4))
    stop, pulse = np.zeros(10, int), np.zeros((10, 4))
    for h in (-0.12, 0.05, 0.1):
        turned = model.wrist_turned(x, h)
        assert turned[3] == pytest.approx(x[3] + h)
        assert np.allclose(model.X_CK(turned, stop, q, pulse), model.X_CK(x, stop, q, pulse), atol=1e-12)
        assert not np.allclose(model.peg_tip_C(turned), model.peg_tip_C(x), atol=1e-4)  # the peg tells
