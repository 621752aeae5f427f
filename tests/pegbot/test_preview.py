"""A saved Meshcat preview opens in headless Chromium and shows the robot."""

import os
import shutil
import subprocess

import cv2
import numpy as np
import pytest

from tests.conftest import DEMO_PLAN_ARGS, run_pegbot

MIN_CAR_PIXELS = 2000  # the blue chassis, seen from the preview's camera at 800x600


def chromium():
    path = shutil.which("chromium") or shutil.which("chromium-browser")
    if path is None:
        if os.environ.get("PEGBOT_REQUIRE_CHROMIUM"):
            pytest.fail("chromium is not installed but PEGBOT_REQUIRE_CHROMIUM is set")
        pytest.skip("chromium is not installed (apt-get install chromium)")
    return path


def screenshot(html, png, tmp_path):
    subprocess.run(
        [
            chromium(),
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            "--enable-unsafe-swiftshader",
            f"--user-data-dir={tmp_path / 'profile'}",
            "--window-size=800,600",
            "--virtual-time-budget=15000",
            f"--screenshot={png}",
            f"file://{html}",
        ],
        capture_output=True,
        timeout=180,
        check=False,
    )
    image = cv2.imread(str(png))
    assert image is not None, "chromium wrote no screenshot"
    return image


def car_pixels(image):
    b, g, r = (image[..., i].astype(int) for i in range(3))
    return int(np.count_nonzero((b > r + 60) & (b > g + 30)))


@pytest.mark.slow
def test_plan_preview_draws_the_robot(tmp_path):
    html = tmp_path / "preview.html"
    r = run_pegbot(*DEMO_PLAN_ARGS, "--html", str(html), timeout=300)
    assert r.returncode == 0, r.stderr
    text = html.read_text()
    assert "<html" in text.lower() and len(text) > 100_000
    image = screenshot(html, tmp_path / "shot.png", tmp_path)
    assert car_pixels(image) > MIN_CAR_PIXELS
    assert image.std() > 5  # not a blank page
    blank = tmp_path / "blank.html"
    blank.write_text("<html><body style='background:white'></body></html>")
    assert car_pixels(screenshot(blank, tmp_path / "blank.png", tmp_path)) == 0


class _FakeStation:
    """A station whose servos echo the command quantised to 0.01 rad, on a counted clock."""

    def __init__(self, q0):
        self.t, self.q = 0.0, np.asarray(q0, dtype=float)

    def time(self):
        return self.t

    def wait(self, dt):
        self.t += dt

    def command_servos(self, q):
        self.q = np.round(np.asarray(q, dtype=float), 2)

    def servo_echo(self):
        return self.q.copy()

    def joint_positions(self):
        return None

    def stop(self):
        pass


def test_the_live_view_draws_the_commanded_and_the_echoed_arm(params):
    from pegbot.preview import LIVE_RATE_HZ, LiveArmView, LiveStation, shared_meshcat

    meshcat = shared_meshcat()
    meshcat.Delete()
    view = LiveArmView(params, meshcat)
    station = LiveStation(_FakeStation(params.home_q), view)
    q = params.home_q + np.array([0.123, -0.0449, 0.2, 0.0])
    station.command_servos(q)
    np.testing.assert_allclose(view.positions("commanded"), q, atol=1e-12)
    np.testing.assert_allclose(view.positions("echoed"), np.round(q, 2), atol=1e-12)
    assert meshcat.HasPath("/drake/commanded") and meshcat.HasPath("/drake/echoed")
    # at most LIVE_RATE_HZ on the station's clock: a command within the period is not drawn
    station.command_servos(params.home_q)
    np.testing.assert_allclose(view.positions("commanded"), q, atol=1e-12)
    station.wait(1.0 / LIVE_RATE_HZ)
    np.testing.assert_allclose(view.positions("commanded"), params.home_q, atol=1e-12)
    assert station.time() == pytest.approx(1.0 / LIVE_RATE_HZ)  # everything else passes through
