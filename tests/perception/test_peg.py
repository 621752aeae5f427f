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
    """A frame of the peg in the kind world (its geometry's test; a lamp-lit peg's below)."""
    scenario = replace(
        Scenario.kind(),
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
    from pegbot.perception.peg import peg_region

    intr, X_EC, r = params.camera.intrinsics, params.camera.X_EC, params.tool.peg_radius_m
    region = peg_region(X_EC, intr, params.tool)
    a_C = X_EC[:3, :3].T @ [1.0, 0.0, 0.0]  # the peg's axis in C
    for k in range(4):
        offset = np.zeros(3) if k == 0 else rng.uniform(-0.003, 0.003, 3)
        frame = _frame(params, offset, depth_noise_m=0.002 * (k % 2), camera_ideal=camera_ideal)
        view = observe_peg(frame.color, frame.depth_m, intr, region=region)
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


def test_a_wooden_desk_is_not_left_out_as_the_peg(params):
    """A GL frame in a drawn classroom (seed 0, episode 136) while the car searched: the
    desk's wood grain is of the peg's colour. Left out by colour alone, the grey bands
    between its streaks, levelled, made rings around the peg's tip and the car aligned on
    nothing; left out where the model puts the peg, only the peg is (and rays whose median
    profile has no contrast are no longer levelled at all)."""
    from pathlib import Path

    import cv2

    from pegbot.perception.peg import peg_ignore_mask, peg_mask, peg_region
    from pegbot.perception.target import TargetDetector

    color = cv2.imread(str(Path(__file__).parent / "data" / "desk_grain_gl.png"))
    region = peg_region(params.camera.X_EC, params.camera.intrinsics, params.tool)
    by_colour = peg_ignore_mask(color)
    where_the_peg_is = peg_ignore_mask(color, region=region)
    assert where_the_peg_is.sum() < 0.2 * by_colour.sum()  # the desk's streaks stay in view
    peg = (peg_mask(color) > 0) & region
    assert peg.sum() > 1000 and where_the_peg_is[peg].all()  # the peg is still left out
    for ignore in (by_colour, where_the_peg_is):
        assert not TargetDetector().detect(color, ignore).found


def test_the_peg_region_holds_the_rendered_peg_under_a_mount_error(params, rng):
    """The peg as rendered with the camera off its mount by up to 3 mm (the eval's draws)
    lies inside the region the model gives it; and the region is a small part of the view."""
    from pegbot.perception.peg import peg_mask, peg_region

    region = peg_region(params.camera.X_EC, params.camera.intrinsics, params.tool)
    assert region.mean() < 0.1
    for _ in range(3):
        offset = rng.uniform(-0.003, 0.003, 3)
        scenario = replace(
            Scenario.kind(), target=TargetPlacement(present=False), camera_offset=tuple(offset)
        )
        station = build_sim_diagram(params, scenario)
        sim, ctx = make_simulator(station, params.home_q)
        color = SimCameraSource(station, sim, ctx).read().color
        peg = peg_mask(color) > 0
        assert peg.sum() > 500 and region[peg].all(), offset


# the camera's mount error drawn for seed 0's episode 148 (m, in C)
LAMP_FRAME_OFFSET_M = (0.0006538204206739217, -0.002757629977602289, 0.0016504509345464814)
LAMP_OFFSET_TOL_M = 3e-4


def test_the_peg_side_a_lamp_burns_white_is_still_the_peg(params):
    """A GL frame of the visual approach in a drawn classroom (seed 0, episode 148): a lamp
    overhead burns the peg's side white, its end alone keeps its colour, and nearer than
    Min-Z the side has few depth returns. Read off its colour alone, the mount came out
    4 mm wrong and the peg hit the board beside the hole; with the burnt-white side joined
    to it where the model puts the peg, the reading is the drawn error's."""
    from pathlib import Path

    import cv2

    from pegbot.perception.peg import peg_region, predicted_peg_top

    data = Path(__file__).parent / "data"
    color = cv2.imread(str(data / "peg_lamp_gl.png"))
    depth_m = cv2.imread(str(data / "peg_lamp_gl_depth_mm.png"), cv2.IMREAD_UNCHANGED) * 1e-3
    intr, X_EC, tool = params.camera.intrinsics, params.camera.X_EC, params.tool
    near_m = predicted_peg_top(X_EC, intr, tool.peg_radius_m, tool.p_ET)[1] + 0.008
    region = peg_region(X_EC, intr, tool)

    def offset(view):
        return camera_offset_from_peg(view, X_EC, intr, tool.peg_radius_m, tool.p_ET, tool.peg_length_m)

    end_only = offset(observe_peg(color, depth_m, intr, near_m=near_m))
    whole = offset(observe_peg(color, depth_m, intr, near_m=near_m, region=region))
    assert np.linalg.norm(end_only - LAMP_FRAME_OFFSET_M) > 0.003  # what the mission had
    assert np.linalg.norm(whole - LAMP_FRAME_OFFSET_M) < LAMP_OFFSET_TOL_M
