"""`pegbot run` on the emulated board leaves the arm where its last frame put it; the
handle it ran on records that pose when it closes, and the next `pegbot jog` on the port
starts there (not at the park pose: no snap back)."""

import json

import numpy as np
import pytest

from pegbot.models.servo_codec import ServoCodec
from tests.conftest import run_pegbot

FRAMES = 5  # the camera's frames: the search reads them all, then the camera has no more
ONE_COUNT_RAD = 0.01  # a PCA9685 count moves these joints by under this (rad)


@pytest.mark.slow
def test_the_jog_after_a_run_starts_where_the_run_left_the_arm(emu, params, tmp_path):
    import cv2

    cam = tmp_path / "camera"
    cam.mkdir()
    for i in range(FRAMES):
        cv2.imwrite(str(cam / f"{i:04d}.png"), np.full((480, 640, 3), 180, np.uint8))
    r = run_pegbot("run", "--port", emu.pty, "--camera", cam, "--search-timeout", "20")
    assert r.returncode == 4 and "camera" in r.stderr, r.stderr  # the camera ran dry mid-search
    # the search's last frame tilted the wrist: tilts (0, -0.2, 0.3), one per frame read
    tilts = (0.0, -0.2, 0.3)
    q_left = params.home_q.copy()
    q_left[3] += tilts[FRAMES % len(tilts)]
    q_left = ServoCodec.from_params(params).quantise(q_left)
    assert abs(q_left[3] - params.park_q[3]) > 0.1  # not the park pose

    r = run_pegbot("jog", "--port", emu.pty, "--joint", "yaw", "--to", "-1.4", "--json")
    assert r.returncode == 0, r.stderr
    q = np.array(json.loads(r.stdout)["q_all_rad"])
    np.testing.assert_allclose(q[1:], q_left[1:], atol=ONE_COUNT_RAD)
