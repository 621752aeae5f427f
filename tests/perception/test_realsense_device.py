"""The RealSense source against a stand-in `pyrealsense2` (the same calls, no device): the
depth stream at robot.toml's profile, the device's intrinsics and extrinsic read and
compared with the model, and recorded in the run log."""

import json
import sys
import types

import numpy as np
import pytest

from pegbot.commands._common import EXIT_DEVICE
from tests.conftest import run_pegbot


class _Intr:
    def __init__(self, w, h, fx, fy, cx, cy):
        self.width, self.height, self.fx, self.fy, self.ppx, self.ppy = w, h, fx, fy, cx, cy
        self.model, self.coeffs = "distortion.brown_conrady", [0.0] * 5


class _Stream:
    def __init__(self, intr):
        self.intr = intr

    def as_video_stream_profile(self):
        return self

    def get_intrinsics(self):
        return self.intr

    def get_extrinsics_to(self, other):
        return types.SimpleNamespace(rotation=[1, 0, 0, 0, 1, 0, 0, 0, 1], translation=[0.015, 0.0, 0.0])


def fake_rs(color_intr, enabled):
    rs = types.ModuleType("pyrealsense2")
    rs.stream = types.SimpleNamespace(color="color", depth="depth")
    rs.format = types.SimpleNamespace(bgr8="bgr8", z16="z16")

    class config:
        def enable_stream(self, stream, w, h, fmt, fps):
            enabled[stream] = (w, h)

    class pipeline:
        def start(self, cfg):
            streams = {
                "color": _Stream(color_intr),
                "depth": _Stream(_Intr(*enabled["depth"], 213.0, 213.0, 211.5, 119.5)),
            }
            device = types.SimpleNamespace(
                first_depth_sensor=lambda: types.SimpleNamespace(get_depth_scale=lambda: 0.001)
            )
            return types.SimpleNamespace(get_device=lambda: device, get_stream=streams.__getitem__)

        def stop(self):
            pass

    rs.config, rs.pipeline = config, pipeline
    rs.align = lambda stream: None
    return rs


@pytest.fixture
def realsense(monkeypatch, params):
    enabled = {}
    i = params.camera.intrinsics
    monkeypatch.setitem(
        sys.modules, "pyrealsense2", fake_rs(_Intr(i.width, i.height, i.fx + 3.0, i.fy, i.cx, i.cy), enabled)
    )
    return enabled


def test_the_depth_stream_runs_at_the_profile_and_the_device_is_read(realsense, params):
    from pegbot.commands._common import open_realsense
    from pegbot.runlog import RunLog

    log = RunLog()
    cam = open_realsense(params, log)
    assert realsense["depth"] == params.camera.depth.size  # Min-Z is the profile's
    assert realsense["color"] == params.camera.intrinsics.size
    assert cam.device.color["fx"] == pytest.approx(params.camera.intrinsics.fx + 3.0)
    assert np.allclose(cam.device.R_color_depth, np.eye(3)) and cam.device.p_color_depth_m == [
        0.015,
        0.0,
        0.0,
    ]
    rec = [r for r in log.records if r["event"] == "camera_device"][0]
    fx = params.camera.intrinsics.fx
    assert rec["mismatches"] == [f"colour fx {fx + 3.0:.3f} px, robot.toml {fx:.3f} px"]
    json.dumps(rec)


def test_without_pyrealsense2_the_camera_commands_say_what_to_install(tmp_path):
    import os

    stub = tmp_path / "stub" / "pyrealsense2"
    stub.mkdir(parents=True)
    (stub / "__init__.py").write_text("raise ImportError('no pyrealsense2 here')\n")
    env = {"PYTHONPATH": str(stub.parent) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    r = run_pegbot("calibrate", "camera", "--out", tmp_path / "c.toml", env=env)
    assert r.returncode == 2 and "pyrealsense2" in r.stderr and "Traceback" not in r.stderr


def test_without_a_camera_plugged_in_it_is_one_line(tmp_path):
    pytest.importorskip("pyrealsense2")
    r = run_pegbot("calibrate", "camera", "--out", tmp_path / "c.toml")
    assert r.returncode == EXIT_DEVICE and "plugged in" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_calibrate_camera_writes_the_device_intrinsics(realsense, params, tmp_path):
    from pegbot.cli import main
    from pegbot.models import load_robot_params

    out = tmp_path / "calibration.toml"
    assert main(["calibrate", "camera", "--out", str(out), "--calibration", "none"]) == 0
    cal = load_robot_params(None, out)
    assert cal.camera.intrinsics.fx == pytest.approx(params.camera.intrinsics.fx + 3.0)
    assert cal.camera.intrinsics.cx == pytest.approx(params.camera.intrinsics.cx)
