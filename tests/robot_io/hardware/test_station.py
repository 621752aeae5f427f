"""The hardware station on a stand-in board and camera: frames stamped on its clock, depth
kept with them, camera faults as device errors."""

import numpy as np
import pytest

from pegbot.models.servo_codec import ServoCodec
from pegbot.perception.sources import Frame as SourceFrame
from pegbot.robot_io.exceptions import CameraLostError, CameraTimeoutError
from pegbot.robot_io.hardware.drivers import ServoFrame
from pegbot.robot_io.hardware.station import HardwareStation


class _Clock:
    def __init__(self):
        self.t = 100.0

    def now(self):
        return self.t

    def sleep(self, dt):
        self.t += max(0.0, dt)

    def stamp(self):
        return self.t


class _Link:
    def __init__(self):
        self.clock = _Clock()


class _Uno:
    """Records what the station sends; every command takes 1 ms of the clock."""

    def __init__(self, params):
        self.link, self.last_frame, self.sent = _Link(), None, []
        self.codec = ServoCodec.from_params(params)

    def set_servo_counts(self, counts):
        counts = self.codec.clip_counts(np.asarray(counts))
        self.sent.append(("S", counts.copy()))
        self.link.clock.t += 1e-3
        self.last_frame = ServoFrame(counts, self.codec.decode(counts))
        return self.last_frame

    def set_speed(self, v):
        self.sent.append(("M", v))
        self.link.clock.t += 1e-3

    def stop(self):
        self.set_speed(0.0)


class _Camera:
    def __init__(self, frames):
        self.frames = list(frames)

    def read(self, timeout_s=1.0):
        f = self.frames.pop(0)
        if isinstance(f, Exception):
            raise f
        return f


def _frame(depth_value):
    return SourceFrame(np.zeros((4, 6, 3), np.uint8), np.full((4, 6), depth_value), 0.0, "test")


def test_a_real_cameras_depth_stays_with_its_frame_as_the_clock_runs(params):
    station = HardwareStation(_Uno(params), params, _Camera([_frame(0.31)]))
    f = station.read_frame()
    station.wait(0.1)  # the wall clock moves on before the mission reads the depth
    assert f.t == pytest.approx(0.002) and np.all(f.depth_m == 0.31)


def test_a_camera_that_gives_nothing_or_fails_is_a_device_error(params):
    station = HardwareStation(_Uno(params), params, _Camera([None, RuntimeError("No device connected")]))
    with pytest.raises(CameraTimeoutError, match="no camera frame"):
        station.read_frame()
    with pytest.raises(CameraLostError, match="No device connected"):
        station.read_frame()


def test_waits_keep_sending_servo_and_motor_frames_at_the_frame_rate(params):
    uno = _Uno(params)
    station = HardwareStation(uno, params, _Camera([]))
    n0 = len(uno.sent)
    station.wait(1.0)
    frames = sum(1 for kind, _ in uno.sent[n0:] if kind == "S")
    assert abs(frames - params.pca9685.frame_hz) <= 1
