"""The hole's pose from one colour image (perception.monocular) against the synthetic
views' truth: a pinhole camera's, and a wide UVC lens's with and without its coefficients."""

from dataclasses import replace

import numpy as np
import pytest

from pegbot.models.board import load_board
from pegbot.models.robot_folders import load_robot
from pegbot.models.scenario import Scenario
from pegbot.perception.geometry import board_edge_radii
from pegbot.perception.monocular import monocular_hole
from pegbot.perception.synthetic import ViewOptions, look_at_board, render_view
from pegbot.perception.target import TargetDetector

MOUTH_TOL_M = 0.0005
AXIS_TOL_RAD = 0.03
PRINT_SCALE_TOL = 0.003  # a tenth of a "fit to page" printer's shrink
N_VIEWS = 10


@pytest.fixture(scope="module")
def board():
    return load_board()


def views(intr, board, seed):
    """Seeded views 0.12-0.22 m from the board, tilted up to 12 deg, rolled, off-centre."""
    rng = np.random.default_rng(seed)
    for i in range(N_VIEWS):
        dist = rng.uniform(0.12, 0.22)
        off = rng.uniform(-0.2, 0.2, 2) * dist * np.array([0.5, 0.35])
        X = look_at_board(dist, np.radians(rng.uniform(-12, 12)), rng.uniform(-np.pi, np.pi), off)
        yield X, ViewOptions(supersample=2, seed=i, noise_grey=2)


def test_the_board_edges_are_the_hole_then_each_rings_two(board):
    radii = board_edge_radii(board)
    assert radii[0] == board.hole_radius_m and len(radii) == 1 + 2 * len(board.ring_centre_radii_m)
    assert np.all(np.diff(radii) > 0)


def test_a_pinhole_views_hole_is_found_where_it_is(params, board):
    intr, det = params.camera.intrinsics, TargetDetector()
    errors, angles = [], []
    for X, opts in views(intr, board, 5):
        v = render_view(intr, board, X, opts)
        d = det.detect(v.color)
        assert d.found
        est = monocular_hole(d.target, intr, board)
        errors.append(np.linalg.norm(est.p_C - v.p_C_true))
        angles.append(np.arccos(np.clip(est.n_C @ v.n_C_true, -1, 1)))
    assert max(errors) < MOUTH_TOL_M and max(angles) < AXIS_TOL_RAD, (errors, angles)


def test_a_wide_lens_needs_its_coefficients(board):
    """LeKiwi's UVC camera with the scenario's lens: the rings bent by the lens (the
    simulator's remap), found within MOUTH_TOL_M with the coefficients; without them some
    ten times as far off, beyond the tolerance."""
    from pegbot.robot_io.sim.uvc import LensDistortion, render_margin_px, widened

    intr = load_robot("lekiwi").camera.intrinsics
    D = np.array(Scenario().lens_distortion)
    margin = render_margin_px(intr, D)
    lens, canvas, det = LensDistortion(intr, D, margin), widened(intr, margin), TargetDetector()
    with_d, without = [], []
    for X, opts in views(intr, board, 6):
        v = render_view(canvas, board, X, opts)
        d = det.detect(lens(v.color))
        assert d.found
        with_d.append(np.linalg.norm(monocular_hole(d.target, intr, board, D).p_C - v.p_C_true))
        without.append(np.linalg.norm(monocular_hole(d.target, intr, board).p_C - v.p_C_true))
    assert max(with_d) < MOUTH_TOL_M, with_d
    assert np.median(without) > max(MOUTH_TOL_M, 10 * np.median(with_d)), without


def test_too_few_edges_give_none(params, board):
    from pegbot.perception.target import Target

    t = Target(np.array([320.0, 240.0]), (10.0, 20.0, 30.0), 1.0, [((320.0, 240.0), (40.0, 40.0), 0.0)])
    assert monocular_hole(t, params.camera.intrinsics, board) is None


def test_the_drilled_rim_fixes_the_rings_print_scale(params, board):
    """Rings printed at 97% (a printer's "fit to page"; the hole is drilled as drawn): with
    the print scale fitted against the rim, the scale within PRINT_SCALE_TOL and the mouth
    within MOUTH_TOL_M of the truth; taking the board's figures instead puts the mouth some
    3% of the range off, beyond the tolerance."""
    intr, det = params.camera.intrinsics, TargetDetector()
    fitted, scales, nominal = [], [], []
    for X, opts in views(intr, board, 7):
        v = render_view(intr, board, X, replace(opts, print_scale=0.97))
        d = det.detect(v.color)
        assert d.found
        est = monocular_hole(d.target, intr, board, fit_print=True)
        fitted.append(np.linalg.norm(est.p_C - v.p_C_true))
        scales.append(est.print_scale)
        nominal.append(np.linalg.norm(monocular_hole(d.target, intr, board).p_C - v.p_C_true))
    assert max(abs(s - 0.97) for s in scales) < PRINT_SCALE_TOL, scales
    assert max(fitted) < MOUTH_TOL_M, fitted
    assert np.median(nominal) > 4 * MOUTH_TOL_M, nominal


def test_without_the_rim_no_print_scale_is_fitted(params, board):
    """The rim hidden (the edges the rings' alone): the board's figures, no scale."""
    intr, det = params.camera.intrinsics, TargetDetector()
    X, opts = next(views(intr, board, 8))
    v = render_view(intr, board, X, opts)
    t = det.detect(v.color).target
    smallest = min(0.25 * sum(e[1]) for e in t.ellipses)  # the rim's, px
    rings_only = replace(t, ellipses=[e for e in t.ellipses if 0.25 * sum(e[1]) > 1.5 * smallest])
    assert len(rings_only.ellipses) == len(t.ellipses) - 1
    est = monocular_hole(rings_only, intr, board, fit_print=True)
    assert est is not None and est.print_scale is None
