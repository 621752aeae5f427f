"""The print's highlight and the camera's white balance: the mirror law, the spot where the
camera sees a light mirrored, clipped to the face; a colour cast balanced to grey."""

import numpy as np
import pytest

from pegbot.models.room import Light, Room
from pegbot.robot_io.sim.d435 import AutoWhiteBalance
from pegbot.robot_io.sim.glare import add_highlights, mirror_point

ANGLE_TOL_RAD = 1e-9
SPOT_TOL_PX = 1.0


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


@pytest.mark.parametrize(
    "light",
    [
        Light("ceiling", (0.3, 0.9, 2.4)),
        Light("ceiling", (-1.0, 0.4, 0.5)),
        Light("window", direction=(0.2, -0.9, -0.4)),
    ],
)
def test_the_mirror_point_obeys_the_mirror_law(light):
    rng = np.random.default_rng(1)
    p_P, n = np.array([0.8, -0.25, 0.15]), np.array([0.0, 1.0, 0.0])
    for _ in range(20):
        c = p_P + [rng.uniform(-0.2, 0.2), rng.uniform(0.05, 0.3), rng.uniform(-0.2, 0.2)]
        m = mirror_point(c, p_P, n, light)
        assert m is not None and abs((m - p_P) @ n) < 1e-12  # on the plane
        to_cam = _unit(c - m)
        to_light = (
            -_unit(light.direction) if light.kind == "window" else _unit(np.asarray(light.position_m) - m)
        )
        # equal angles with the normal, in one plane with it
        assert abs(to_cam @ n - to_light @ n) < ANGLE_TOL_RAD
        assert abs(np.cross(to_cam, to_light) @ np.cross(n, to_cam + to_light)) < 1e-9


def test_a_light_behind_the_face_makes_no_highlight():
    p_P, n = np.zeros(3), np.array([0.0, 1.0, 0.0])
    assert mirror_point(np.array([0.0, 0.2, 0.0]), p_P, n, Light("ceiling", (0.0, -0.5, 2.0))) is None
    assert (
        mirror_point(np.array([0.0, 0.2, 0.0]), p_P, n, Light("window", direction=(0.0, 1.0, -0.2))) is None
    )


def test_the_spot_sits_where_the_camera_sees_the_light_mirrored_and_stays_on_the_face():
    K = np.array([[600.0, 0, 320], [0, 600.0, 240], [0, 0, 1]])
    # the face: z_H = 0, facing the camera at 0.2 m along -z_H; the camera C = W, looking along +z
    X_WH = np.eye(4)
    X_WH[2, 3] = 0.2
    X_WC = np.eye(4)
    light = Light("window", direction=(0.0, 0.1, 1.0), intensity=1.0, kelvin=None)  # from above the camera
    room = Room((light,), gloss=0.3, gloss_width_rad=0.05)
    img = np.full((480, 640, 3), 100, np.uint8)
    add_highlights(img, X_WC, K, X_WH, (0.05, 0.05), room)
    m = mirror_point(X_WC[:3, 3], X_WH[:3, 3], -X_WH[:3, 2], light)
    uv = (K @ m)[:2] / m[2]
    w = img[..., 0].astype(float) - 100.0  # the light added
    vs, us = np.mgrid[: img.shape[0], : img.shape[1]]
    centre = np.array([(w * us).sum(), (w * vs).sum()]) / w.sum()
    assert np.hypot(*(centre - uv)) <= SPOT_TOL_PX
    assert img[..., 0].max() == 100 + round(255 * 0.3)  # its peak: the gloss at nominal exposure
    glossy = np.full_like(img, 100)
    add_highlights(glossy, X_WC, K, X_WH, (0.05, 0.05), Room((light,), gloss=1.0, gloss_width_rad=0.05))
    assert glossy.max() == 255  # a glossy print's highlight saturates
    # outside the face's outline (+-0.05 m at 0.2 m: +-150 px about the centre) nothing is added
    outside = np.ones(img.shape[:2], bool)
    outside[240 - 149 : 240 + 150, 320 - 149 : 320 + 150] = False
    assert (img[outside] == 100).all()


def test_matte_paper_has_no_highlight():
    img = np.full((48, 64, 3), 100, np.uint8)
    X_WH = np.eye(4)
    X_WH[2, 3] = 0.2
    add_highlights(img, np.eye(4), np.diag([60.0, 60.0, 1.0]), X_WH, (0.05, 0.05), Room(gloss=0.0))
    assert (img == 100).all()


def test_white_balance_greys_a_colour_cast_within_its_gains():
    awb = AutoWhiteBalance()
    means = np.array([160.0, 120.0, 80.0])  # a warm bulb's cast on a grey scene
    for _ in range(30):
        g = awb.update(means)
    balanced = g * means
    assert np.ptp(balanced) < 1e-6 * balanced.mean()
    g = AutoWhiteBalance().update([250.0, 10.0, 10.0])  # a red scene is not made grey
    assert g.max() <= AutoWhiteBalance.GAIN_MAX and g.min() >= AutoWhiteBalance.GAIN_MIN
