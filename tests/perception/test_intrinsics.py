"""A lens's calibration from ChArUco views (perception.charuco.calibrate_intrinsics) against
the views' truth: synthetic boards warped onto a pinhole canvas and bent by LeKiwi's UVC
lens (the simulator's remap), the intrinsics and the distortion recovered."""

import cv2
import numpy as np
import pytest

from pegbot.models.charuco import load_charuco
from pegbot.models.robot_folders import load_robot
from pegbot.models.scenario import Scenario
from pegbot.perception.charuco import CharucoFinder, calibrate_intrinsics
from pegbot.robot_io.sim.uvc import LensDistortion, render_margin_px, widened

PX_PER_M = 8000.0
FOCAL_TOL = 0.005  # relative
CENTRE_TOL_PX = 2.0
# the true lens against the one found, over the whole image (px): twenty views pin the
# principal point to a pixel or so, as a real calibration's do
REPROJECTION_MEDIAN_TOL_PX = 1.5
REPROJECTION_P90_TOL_PX = 2.5  # the image's far corners, least seen, the worst


def view(board_img, canvas, X_CK, lens):
    """The board at pose X_CK (the board frame K in the camera's C) on the pinhole canvas,
    rendered at twice its pixels and averaged down (a sensor's pixel integrates its area),
    then bent by `lens`."""
    s = 2
    K = np.array(
        [
            [s * canvas.fx, 0, s * canvas.cx + 0.5 * (s - 1)],
            [0, s * canvas.fy, s * canvas.cy + 0.5 * (s - 1)],
            [0, 0, 1],
        ]
    )
    S = np.array(
        [[1 / PX_PER_M, 0, 0.5 / PX_PER_M], [0, 1 / PX_PER_M, 0.5 / PX_PER_M], [0, 0, 1.0]]
    )  # px -> K (m)
    H = K @ np.column_stack([X_CK[:3, 0], X_CK[:3, 1], X_CK[:3, 3]]) @ S
    fine = cv2.warpPerspective(board_img, H, (s * canvas.width, s * canvas.height), borderValue=128)
    flat = cv2.resize(fine, (canvas.width, canvas.height), interpolation=cv2.INTER_AREA)
    return cv2.cvtColor(lens(flat), cv2.COLOR_GRAY2BGR)


def pose(rng, spec):
    """The board 0.18-0.30 m ahead, tilted up to 35 deg, off the axis so that it covers the
    image's corners in some views."""
    from scipy.spatial.transform import Rotation

    w, h = spec.size_m
    R = Rotation.from_euler("xyz", [rng.uniform(-0.6, 0.6), rng.uniform(-0.6, 0.6), rng.uniform(-0.3, 0.3)])
    X = np.eye(4)
    X[:3, :3] = R.as_matrix()
    z = rng.uniform(0.18, 0.30)
    centre = np.array([rng.uniform(-0.55, 0.55) * z, rng.uniform(-0.4, 0.4) * z, z])
    X[:3, 3] = centre - X[:3, :3] @ np.array([w / 2, h / 2, 0.0])
    return X


def test_the_uvc_lens_is_recovered_from_twenty_views():
    intr = load_robot("lekiwi").camera.intrinsics
    D = np.array(Scenario().lens_distortion)
    margin = render_margin_px(intr, D)
    canvas, lens = widened(intr, margin), LensDistortion(intr, D, margin)
    spec = load_charuco()
    board_img = spec.image(px_per_m=PX_PER_M)
    finder, rng, views = CharucoFinder(spec), np.random.default_rng(4), []
    while len(views) < 20:
        v = finder.find(view(board_img, canvas, pose(rng, spec), lens))
        if v is not None and len(v) >= 12:
            views.append(v)
    found = calibrate_intrinsics(views, spec, intr.size)
    assert found.K[0, 0] == pytest.approx(intr.fx, rel=FOCAL_TOL)
    assert found.K[1, 1] == pytest.approx(intr.fy, rel=FOCAL_TOL)
    assert abs(found.K[0, 2] - intr.cx) < CENTRE_TOL_PX and abs(found.K[1, 2] - intr.cy) < CENTRE_TOL_PX
    # the lens found bends every ray of the view as the true one does
    u, v = np.meshgrid(np.linspace(20, intr.width - 20, 12), np.linspace(20, intr.height - 20, 9))
    rays = cv2.undistortPoints(np.stack([u.ravel(), v.ravel()], 1)[:, None], intr.K, D)[:, 0]
    pts = np.column_stack([rays, np.ones(len(rays))])
    again = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), found.K, found.distortion)[0][:, 0]
    miss = np.linalg.norm(again - np.stack([u.ravel(), v.ravel()], 1), axis=1)
    assert np.median(miss) < REPROJECTION_MEDIAN_TOL_PX, miss
    assert np.percentile(miss, 90) < REPROJECTION_P90_TOL_PX, miss
    np.testing.assert_allclose(found.distortion[:2], D[:2], atol=0.01)  # k1, k2
    assert found.rms_px < 0.5


def test_too_few_views_are_refused_saying_what_a_lens_needs():
    from pegbot.perception.charuco import CharucoView

    spec = load_charuco()
    few = [CharucoView(np.arange(12), np.zeros((12, 2)))] * 3
    with pytest.raises(ValueError, match="a lens needs 6"):
        calibrate_intrinsics(few, spec, (640, 480))
