"""The target detector on generated views with known truth."""

import dataclasses

import numpy as np
import pytest

from pegbot.models.board import load_board
from pegbot.perception.geometry import back_project, estimate_hole, to_base
from pegbot.perception.hough import OpenCVHough, SeedHough
from pegbot.perception.synthetic import ViewOptions, look_at_board, render_view
from pegbot.perception.target import TargetDetector, TargetParams

MEDIAN_CENTRE_TOL_PX = 0.2
WORST_CENTRE_TOL_PX = 0.6
HOLE_POSITION_TOL_M = 0.002
AXIS_TOL_RAD = np.radians(1.5)


@pytest.fixture(scope="module")
def board():
    return load_board()


@pytest.fixture(scope="module")
def intr(params):
    return params.camera.intrinsics


def positive_views(rng, n):
    """Seeded views across distance, tilt (<= 15 deg), roll, offset, light, blur, noise, distractors."""
    for i in range(n):
        dist = rng.uniform(0.12, 0.30)
        tilt = np.radians(rng.uniform(-15, 15))
        roll = rng.uniform(-np.pi, np.pi)
        off = rng.uniform(-0.25, 0.25, 2) * dist * np.array([0.5, 0.35])
        distractors = []
        if i % 2 == 0:
            distractors.append({"x": 0.055, "y": rng.uniform(-0.06, 0.06), "r": 0.01, "width": 0.003})
        if i % 3 == 0:
            distractors.append({"x": -0.055, "y": 0.05, "r": 0.008, "width": 0.0})
        opts = ViewOptions(
            lighting_gradient=rng.uniform(0, 0.8),
            lighting_angle_rad=rng.uniform(0, 2 * np.pi),
            blur_sigma_px=rng.uniform(0, 1.5),
            noise_grey=rng.uniform(0, 6),
            depth_noise_m=0.001,
            distractors=distractors,
            supersample=2,
            seed=i,
        )
        yield look_at_board(dist, tilt, roll, off), opts


def test_positives_found_with_subpixel_centre(intr, board, rng):
    detector = TargetDetector()
    errors, hole_errors, axis_errors = [], [], []
    for X_CH, opts in positive_views(rng, 14):
        view = render_view(intr, board, X_CH, opts)
        det = detector.detect(view.color)
        assert det.found, (X_CH, opts)
        errors.append(np.linalg.norm(det.target.uv - view.uv_true))
        depth_mm = np.rint(view.depth_m * 1000) / 1000  # what a 16-bit mm PNG keeps
        hole = estimate_hole(det.target, depth_mm, intr)
        assert hole is not None
        hole_errors.append(np.linalg.norm(hole.p_C - view.p_C_true))
        axis_errors.append(np.arccos(np.clip(hole.n_C @ view.n_C_true, -1, 1)))
        assert 0.5 <= det.target.confidence <= 1.0
    assert np.median(errors) <= MEDIAN_CENTRE_TOL_PX
    assert max(errors) <= WORST_CENTRE_TOL_PX
    assert max(hole_errors) <= HOLE_POSITION_TOL_M
    assert max(axis_errors) <= AXIS_TOL_RAD


@pytest.mark.parametrize("scale", [0.7, 1.4])
def test_other_print_scales(intr, board, scale):
    scaled = dataclasses.replace(
        board,
        ring_centre_radii_m=tuple(r * scale for r in board.ring_centre_radii_m),
        ring_width_m=board.ring_width_m * scale,
        hole_radius_m=board.hole_radius_m * scale,
    )
    view = render_view(intr, scaled, look_at_board(0.2, 0.1), ViewOptions(supersample=2))
    det = TargetDetector().detect(view.color)
    assert det.found
    assert np.linalg.norm(det.target.uv - view.uv_true) < WORST_CENTRE_TOL_PX


@pytest.mark.parametrize(
    "rings, distractors",
    [
        ((0.011, 0.017), []),  # two rings
        ((0.017,), []),  # one ring
        ((), []),  # a bare hole
        (
            (),
            [
                {"x": -0.03, "y": 0.0, "r": 0.012, "width": 0.003},
                {"x": 0.0, "y": 0.03, "r": 0.017, "width": 0.003},
                {"x": 0.03, "y": -0.01, "r": 0.023, "width": 0.003},
            ],
        ),  # three circles, not concentric
        (
            (0.011, 0.017),
            [{"x": 0.05, "y": 0.04, "r": 0.01, "width": 0.003}],
        ),  # two rings and a ring elsewhere
    ],
)
def test_negatives(intr, board, rings, distractors):
    b = dataclasses.replace(board, ring_centre_radii_m=rings)
    for backend in (SeedHough(), OpenCVHough()):
        view = render_view(
            intr, b, look_at_board(0.18, 0.05), ViewOptions(distractors=distractors, supersample=2)
        )
        det = TargetDetector(backend).detect(view.color)
        assert not det.found, backend.name


def test_blank_image_is_no_target():
    det = TargetDetector().detect(np.full((480, 640), 128, np.uint8))
    assert det.target is None and not det.found and det.circles == []


def test_opencv_backend_finds_a_clean_target(intr, board):
    view = render_view(intr, board, look_at_board(0.2, 0.0), ViewOptions(supersample=2))
    det = TargetDetector(OpenCVHough()).detect(view.color)
    assert det.found
    assert np.linalg.norm(det.target.uv - view.uv_true) < 1.0


def test_hough_votes_find_every_edge(intr, board):
    """The seed's transform alone: a centre with both polarities and all seven edges."""
    view = render_view(intr, board, look_at_board(0.15, 0.0), ViewOptions(supersample=2))
    circles = SeedHough().detect(view.color, TargetDetector().params.hough)
    at_centre = [c for c in circles if np.hypot(c.u - view.uv_true[0], c.v - view.uv_true[1]) < 2.0]
    f = intr.fx / 0.15
    expected = [board.hole_radius_m * f] + [
        (rc + s * board.ring_width_m / 2) * f for rc in board.ring_centre_radii_m for s in (-1, 1)
    ]
    for r in expected:
        assert min(abs(c.r - r) for c in at_centre) < 4.0, r
    assert {c.polarity for c in at_centre} == {1, -1}


def test_back_projection_inverts_projection(intr, rng):
    p = np.column_stack([rng.uniform(-0.1, 0.1, 50), rng.uniform(-0.1, 0.1, 50), rng.uniform(0.1, 1, 50)])
    uv = intr.project(p)
    np.testing.assert_allclose(back_project(uv[:, 0], uv[:, 1], p[:, 2], intr), p, atol=1e-12)


def test_to_base_chain(params, kin, rng):
    q = rng.uniform(params.limits.lower, params.limits.upper)
    X_BE, X_EC = kin.fk(q), params.camera.X_EC
    n_C = X_EC[:3, :3].T @ np.array([1.0, 0.0, 0.0])  # the peg's direction seen from the camera
    p_C = np.array([0.01, -0.02, 0.2])
    p_B, n_B = to_base(p_C, n_C, X_BE, X_EC)
    X_BC = X_BE @ X_EC
    np.testing.assert_allclose(np.linalg.inv(X_BC) @ np.append(p_B, 1), np.append(p_C, 1), atol=1e-12)
    np.testing.assert_allclose(n_B, kin.tool_direction(q), atol=1e-12)
    # the default mount looks along the peg, tilted down by 0.14 rad
    assert np.degrees(np.arccos(n_C[2])) == pytest.approx(np.degrees(0.14), abs=1e-9)


OCCLUDED_CENTRE_TOL_PX = 0.5


def test_the_peg_in_front_of_the_board_is_left_out(intr, board):
    """The peg, seen from behind, points at the hole: it hides the hole's lower part and a
    sector of every ring. Ignored, it neither hides the target nor pulls its centre."""
    import cv2

    from pegbot.perception.peg import peg_ignore_mask

    view = render_view(intr, board, look_at_board(0.125), ViewOptions(noise_grey=2.0, seed=3))
    u, v = view.uv_true
    color = view.color.copy()
    brass = (40, 150, 200)  # BGR
    cv2.rectangle(color, (int(u - 20), int(v + 5)), (int(u + 20), 480), brass, -1)
    cv2.ellipse(color, (int(u), int(v + 5)), (20, 8), 0, 0, 360, brass, -1)
    ignore = peg_ignore_mask(color)
    # not ignored, its edges pass for the rings' unless the print's proportions are checked
    pulled = TargetDetector(params=TargetParams(ring_ratios=None)).detect(color)
    assert not pulled.found or np.linalg.norm(pulled.target.uv - view.uv_true) > 1.0
    det = TargetDetector().detect(color, ignore)
    assert det.found
    assert np.linalg.norm(det.target.uv - view.uv_true) < OCCLUDED_CENTRE_TOL_PX
    depth = view.depth_m.copy()
    depth[ignore] = 0.11  # the peg's surface, well in front of the board
    hole = estimate_hole(det.target, depth, intr, ignore)
    assert np.linalg.norm(hole.p_C - view.p_C_true) < HOLE_POSITION_TOL_M
    np.testing.assert_allclose(hole.n_C, view.n_C_true, atol=0.02)


def test_a_peg_over_the_hole_near_the_image_edge_does_not_pull_the_centre(intr, board):
    """At the final standoff the hole sits low in the image (its outer ring cut by the
    border) and the peg covers its centre, the peg's shaded side too dark for its colour
    mask: the hole's own edge is then mostly hidden, and its short arc's ellipse is left
    out rather than pulling the centre (it pulled the simulated servo's by up to 5 px)."""
    import cv2

    from pegbot.perception.peg import peg_ignore_mask

    view = render_view(
        intr,
        board,
        look_at_board(0.128, 0.0, 0.0, (0.003, 0.033)),
        ViewOptions(noise_grey=2.0, blur_sigma_px=0.8, seed=3),
    )
    u, v = (int(x) for x in view.uv_true)
    assert v + board.ring_centre_radii_m[-1] / 0.128 * intr.fy > intr.height  # the outer ring is cut
    color = view.color.copy()
    cv2.rectangle(color, (u - 20, v - 5), (u + 20, v + 55), (40, 150, 200), -1)
    cv2.ellipse(color, (u, v - 5), (20, 8), 0, 0, 360, (40, 150, 200), -1)
    cv2.circle(color, (u + 5, v + 55), 22, (200, 160, 60), -1)
    for k, g in enumerate((22, 28, 34, 40)):  # the shaded side: dark, of no hue the mask takes
        cv2.rectangle(color, (u - 24 + 2 * k, v - 5), (u - 23 + 2 * k, v + 55), (g + 8, g, g - 6), -1)
    ignore = peg_ignore_mask(color)
    assert not ignore[v, u - 23]  # the shade is not masked: the detector must cope with it
    det = TargetDetector().detect(color, ignore)
    assert det.found
    assert np.linalg.norm(det.target.uv - view.uv_true) < OCCLUDED_CENTRE_TOL_PX


EDGE_LINE_TOL_PX = 1e-9


def test_the_centre_is_the_edges_intercept_without_the_odd_edge(rng):
    """Ellipse centres drifting linearly with the squared radius give the intercept; an
    edge far off that line is left out, and the rest give the intercept again."""
    from pegbot.perception.target import EDGE_OUTLIER_PX, centre_intercept

    c0, drift = np.array([320.4, 250.7]), np.array([2e-4, -3e-4])
    rs = np.array([20.0, 33.0, 45.0, 58.0, 70.0, 83.0, 95.0])
    cs = c0 + rs[:, None] ** 2 * drift
    w = rng.uniform(100, 360, len(rs))
    centre, kept = centre_intercept(cs, rs, w)
    np.testing.assert_allclose(centre, c0, atol=EDGE_LINE_TOL_PX)
    assert kept.all()
    odd = cs.copy()
    odd[0] += [17.6, 12.4]  # the hole's edge fitted on a short arc
    centre, kept = centre_intercept(odd, rs, w)
    np.testing.assert_allclose(centre, c0, atol=EDGE_LINE_TOL_PX)
    assert kept.tolist() == [False] + [True] * 6
    near = cs.copy()
    near[3] += [0.5 * EDGE_OUTLIER_PX, 0.0]  # within the tolerance: kept, and it counts
    A = np.stack([np.ones_like(rs), rs**2], 1) * np.sqrt(w)[:, None]
    expected = np.linalg.lstsq(A, near * np.sqrt(w)[:, None], rcond=None)[0][0]
    centre, kept = centre_intercept(near, rs, w)
    assert kept.all()
    np.testing.assert_allclose(centre, expected, atol=EDGE_LINE_TOL_PX)


def test_column_nanmedian_matches_numpy(rng):
    from pegbot.perception.target import _column_nanmedian

    for _ in range(100):
        a = rng.normal(size=(int(rng.integers(1, 60)), int(rng.integers(1, 30))))
        a[rng.random(a.shape) < 0.5] = np.nan
        a[0] = rng.normal(size=a.shape[1])  # every column has a value
        np.testing.assert_allclose(_column_nanmedian(a), np.nanmedian(a, axis=0), rtol=0, atol=1e-12)
        full = a[0:1].repeat(3, axis=0) + rng.normal(size=(3, a.shape[1]))  # no NaN at all
        np.testing.assert_array_equal(_column_nanmedian(full), np.median(full, axis=0))
    assert np.isnan(_column_nanmedian(np.full((5, 2), np.nan))).all()  # nothing seen: no value


def test_deciles_are_numpys_percentiles(rng):
    from pegbot.perception.target import _deciles

    for n in rng.integers(8, 400, size=300):
        profile = rng.uniform(0.0, 255.0, n)
        profile[rng.random(n) < 0.3] = np.round(profile[0])  # ties, as a flat ring gives
        np.testing.assert_allclose(_deciles(profile), np.percentile(profile, [10, 90]), rtol=0, atol=1e-12)


def test_polar_masks_match_a_per_sample_recomputation(rng):
    """The unwrapped image's masks: a sample is in the image when its point (centre + r
    (cos, sin) px) is, and seen unless its nearest pixel is ignored."""
    from pegbot.perception.target import _COS, _SIN, N_ANGLES

    H, W, R = 480, 640, 207
    det = TargetDetector()
    gray_f = rng.uniform(0, 255, (H, W)).astype(np.float32)
    for _ in range(30):
        ignore = np.zeros((H, W), bool)
        for _ in range(3):
            y, x = rng.integers(0, H), rng.integers(0, W)
            ignore[y : y + rng.integers(2, 120), x : x + rng.integers(2, 120)] = True
        centre = rng.uniform([-5.0, -5.0], [W + 5.0, H + 5.0])
        _, inside, seen = det._polar(gray_f, centre, R, ignore)
        r = np.arange(R)[None, :]
        x, y = centre[0] + r * _COS[:, None], centre[1] + r * _SIN[:, None]
        inside_ref = (x >= 0) & (x <= W - 1) & (y >= 0) & (y <= H - 1)
        xi, yi = np.clip(np.rint(x).astype(int), 0, W - 1), np.clip(np.rint(y).astype(int), 0, H - 1)
        assert inside.shape == (N_ANGLES, R)
        np.testing.assert_array_equal(inside, inside_ref)
        np.testing.assert_array_equal(seen, inside_ref & ~ignore[yi, xi])


SHADOW_CENTRE_TOL_PX = 1.0


def shadowed(view, board, X_CH, intr, rng, factor):
    """The view with a hard shadow (the forearm's, from a lamp above): a square 2 outer
    ring radii across, turned a drawn angle, its centre a drawn 0.3-0.6 of that radius off
    the hole's image: most of each ring and the paper between them in it, the board beyond
    lit."""
    r_px = intr.fx * board.ring_centre_radii_m[-1] / X_CH[2, 3]
    phi = rng.uniform(0, 2 * np.pi)
    c = view.uv_true + rng.uniform(0.3, 0.6) * r_px * np.array([np.cos(phi), np.sin(phi)])
    H, W = view.color.shape[:2]
    u, v = np.meshgrid(np.arange(W) - c[0], np.arange(H) - c[1])
    along, across = u * np.cos(phi) + v * np.sin(phi), -u * np.sin(phi) + v * np.cos(phi)
    dark = (np.abs(along) <= r_px) & (np.abs(across) <= r_px)
    color = view.color.astype(float)
    color[dark] *= factor
    return np.clip(np.rint(color), 0, 255).astype(np.uint8)


def test_rings_half_in_a_hard_shadow_are_found(intr, board, rng):
    """The paper in the shadow darker than the lit rings' level (VTK's shadows of the arm
    lost three final approaches of 168 in the unkind world): each ray levelled by its own
    light finds the target, the centre within SHADOW_CENTRE_TOL_PX."""
    detector = TargetDetector()
    errors = []
    for i in range(12):
        X_CH = look_at_board(rng.uniform(0.1, 0.2), np.radians(rng.uniform(-10, 10)))
        view = render_view(intr, board, X_CH, ViewOptions(noise_grey=2.0, blur_sigma_px=0.7, seed=i))
        image = shadowed(view, board, X_CH, intr, rng, rng.uniform(0.4, 0.55))
        det = detector.detect(image)
        assert det.found, i
        errors.append(np.linalg.norm(det.target.uv - view.uv_true))
    assert max(errors) <= SHADOW_CENTRE_TOL_PX, errors


def test_a_double_ring_sticker_on_a_wall_page_is_not_levelled_into_a_target():
    """A frame's corner from VTK in a drawn room (seed 0, episode 55): two thin rings on a
    page on the wall, the page's faint edge beyond them. Levelled without bounds, the edge
    became a third ring and the car aligned on the wall."""
    from pathlib import Path

    import cv2

    image = cv2.imread(str(Path(__file__).parent / "data" / "wall_sticker_vtk.png"))
    det = TargetDetector().detect(image)
    assert len(det.circles) > 0 and not det.found


def test_a_bare_wall_at_a_high_gain_is_not_levelled_into_a_target(params):
    """A GL frame of a drawn classroom (seed 5, episode 9) while the car searched: a bare
    wall, the peg in front of it. The rays' median profile is flat (under 2 grey), but the
    sensor's noise at its gain spans more than LEVEL_MIN_SPAN_GREY within a window; levelled,
    it made three rings in the print's ratios round the peg's tip and the car aligned on
    nothing. Rays are levelled only where their median profile has the detector's contrast."""
    from pathlib import Path

    import cv2

    from pegbot.mission.sighting import peg_region_of
    from pegbot.perception.peg import peg_ignore_mask
    from pegbot.perception.target import levelled, to_gray

    color = cv2.imread(str(Path(__file__).parent / "data" / "bare_wall_gain_gl.png"))
    ignore = peg_ignore_mask(color, region=peg_region_of(params))
    detector = TargetDetector()
    det = detector.detect(color, ignore)
    assert len(det.circles) > 0 and not det.found
    # what the levelling alone made of it: three rings in the print's ratios
    polar, inside, seen = detector._polar(
        to_gray(color).astype(np.float32), np.array([322.0, 352.0]), 207, ignore
    )
    rings, contrast, _ = detector._rings(polar, inside, seen)
    assert rings == [] and contrast < 2.0
    rings, _, _ = detector._rings(levelled(polar, seen, 21), inside, seen)
    assert detector._first_triple(rings) is not None
