"""The camera mount's offset read off the peg, against the simulator's rendered camera."""

from dataclasses import replace

import numpy as np
import pytest

from pegbot.models.scenario import Flaws, Scenario, TargetPlacement
from pegbot.perception.peg import camera_offset_from_peg, observe_peg
from pegbot.robot_io.sim.simulated import SimCameraSource, build_sim_diagram, make_simulator

# Across the peg the depth image's thousands of surface points pin the offset down; along
# it only the tip's rim does, within about a pixel row (0.6 mm of peg at this view).
ACROSS_TOL_M = 3e-4
ALONG_TOL_M = 6e-4


def _frame(params, offset, depth_noise_m, camera_ideal):
    scenario = replace(
        Scenario(),
        target=TargetPlacement(present=False),
        camera_offset=tuple(offset),
        depth_noise_m=depth_noise_m,
        pixel_noise=3.0,
        flaws=replace(Flaws(), camera_ideal=camera_ideal),
    )
    station = build_sim_diagram(params, scenario)
    sim, ctx = make_simulator(station, params.home_q)
    return SimCameraSource(station, sim, ctx).read()


@pytest.mark.slow
@pytest.mark.parametrize("camera_ideal, min_points", [(True, 900), (False, 300)])
def test_offset_in_all_three_axes_from_the_rendered_peg(params, rng, camera_ideal, min_points):
    """The ideal camera gives depth on the whole peg; the D435i at its 424x240 profile on the
    part beyond its Min-Z and outside the depth edges: enough for the same tolerances."""
    intr, X_EC, r = params.camera.intrinsics, params.camera.X_EC, params.tool.peg_radius_m
    a_C = X_EC[:3, :3].T @ [1.0, 0.0, 0.0]  # the peg's axis in C
    for k in range(4):
        offset = np.zeros(3) if k == 0 else rng.uniform(-0.003, 0.003, 3)
        frame = _frame(params, offset, depth_noise_m=0.002 * (k % 2), camera_ideal=camera_ideal)
        view = observe_peg(frame.color, frame.depth_m, intr)
        assert view is not None and len(view.points_C) > min_points
        err = camera_offset_from_peg(view, X_EC, intr, r, params.tool.p_ET, params.tool.peg_length_m) - offset
        along = err @ a_C
        assert abs(along) < ALONG_TOL_M, (offset, err)
        assert np.linalg.norm(err - along * a_C) < ACROSS_TOL_M, (offset, err)
        # without depth only the shift across the optical axis is seen; along it is lost
        image_only = camera_offset_from_peg(observe_peg(frame.color, None, None).top_uv, X_EC, intr, r)
        assert image_only[2] == 0.0


def test_no_peg_in_view_is_none(params):
    grey = np.full((480, 640, 3), 128, np.uint8)
    assert observe_peg(grey, np.zeros((480, 640)), params.camera.intrinsics) is None
    assert observe_peg(grey, None, None) is None


def test_depth_points_a_whole_mount_offset_away_are_still_fitted(params, rng):
    """Points on the peg's side seen through a mount 3 mm off in every axis: every point is
    farther from the model's circle than the trimming band at first."""
    X_EC, r, L = params.camera.X_EC, params.tool.peg_radius_m, params.tool.peg_length_m
    offset = np.array([0.003, -0.003, 0.003])
    X_true = X_EC.copy()
    X_true[:3, 3] += X_EC[:3, :3] @ offset
    X_CE = np.linalg.inv(X_true)
    s, t = rng.uniform(-L + 0.005, -0.002, 600), rng.uniform(np.pi, 2 * np.pi, 600)  # the upper half
    pts_E = np.stack([s, r * np.cos(t), -r * np.sin(t)], 1)
    pts_C = pts_E @ X_CE[:3, :3].T + X_CE[:3, 3] + rng.normal(0.0, 1e-4, (600, 3))
    from pegbot.perception.peg import PegView, predicted_peg_top

    top, _ = predicted_peg_top(X_true, params.camera.intrinsics, r)
    est = camera_offset_from_peg(PegView(top, pts_C), X_EC, params.camera.intrinsics, r, (0.0, 0.0), L)
    np.testing.assert_allclose(est, offset, atol=ACROSS_TOL_M)


def test_a_narrow_arc_of_depth_points_is_fitted_without_losing_them(params, rng):
    """What the D435i leaves of the peg once its depth edges and Min-Z are cut away: a strip
    of the side that faces the camera, seen through a mount some 4 mm off. The first
    Gauss-Newton step on such a strip overshoots; the fit must not lose its points there."""
    from pegbot.perception.peg import PegView, predicted_peg_top

    X_EC, r, L = params.camera.X_EC, params.tool.peg_radius_m, params.tool.peg_length_m
    offset = np.array([-0.0026, -0.0028, -0.0014])
    X_true = X_EC.copy()
    X_true[:3, 3] += X_EC[:3, :3] @ offset
    X_CE = np.linalg.inv(X_true)
    s, t = rng.uniform(-L + 0.005, -0.002, 3000), rng.uniform(0.0, 2 * np.pi, 3000)
    pts_E = np.stack([s, r * np.cos(t), r * np.sin(t)], 1)
    normals_E = np.stack([np.zeros_like(t), np.cos(t), np.sin(t)], 1)
    pts_C = pts_E @ X_CE[:3, :3].T + X_CE[:3, 3]
    normals_C = normals_E @ X_CE[:3, :3].T
    a_C = X_EC[:3, :3].T @ [1.0, 0.0, 0.0]
    toward = -(pts_C - np.outer(pts_C @ a_C, a_C))  # toward the camera, across the axis
    toward /= np.linalg.norm(toward, axis=1, keepdims=True)
    facing = np.einsum("ij,ij->i", normals_C, toward) > np.cos(np.radians(35))  # inside the edges
    pts_C = pts_C[facing] + rng.normal(0.0, 1e-4, (int(facing.sum()), 3))
    top, _ = predicted_peg_top(X_true, params.camera.intrinsics, r)
    assert len(pts_C) > 300
    est = camera_offset_from_peg(PegView(top, pts_C), X_EC, params.camera.intrinsics, r, (0.0, 0.0), L)
    err = est - offset
    assert np.linalg.norm(err - (err @ a_C) * a_C) < ACROSS_TOL_M, (est, offset)
    assert abs(err @ a_C) < ALONG_TOL_M, (est, offset)


def test_a_washed_out_peg_is_taken_in_by_its_depth():
    """An overhead lamp burns the peg's top white: its colour finds the lower part only; the
    depth nearer than its far rim joins the rest, and nothing beyond (the board)."""
    from pegbot.perception.peg import _grown_by_depth

    peg = np.zeros((60, 40), bool)
    peg[40:55, 15:25] = True  # the coloured part
    depth = np.full(peg.shape, 0.2)  # the board
    depth[10:55, 15:25] = 0.12  # the whole peg
    depth[2:6, 2:6] = 0.11  # something near but apart from the peg
    grown = _grown_by_depth(peg, depth, 0.13)
    expected = np.zeros_like(peg)
    expected[10:55, 15:25] = True
    assert np.array_equal(grown, expected)
