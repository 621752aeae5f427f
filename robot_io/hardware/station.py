"""The hardware station: the real robot (the Uno over its serial link, and a camera source)
behind the station interface, on the link's clock (the wall clock; the simulation's under
firmware in the loop). Every wait keeps sending the servo frame and the base command at the
PCA9685's frame rate, which also feeds the firmware's 300 ms watchdog; every camera read
has a timeout, and a camera that gives no frame in time, or fails, is a device error.
"""

from __future__ import annotations

import numpy as np

from pegbot.models import RobotParams
from pegbot.robot_io.exceptions import CameraLostError, CameraTimeoutError
from pegbot.robot_io.hardware.drivers import Uno
from pegbot.robot_io.parts import robot_parts
from pegbot.robot_io.station import CommandEcho, Frame

CAMERA_TIMEOUT_S = 1.0


def park_pose(params: RobotParams) -> np.ndarray:
    """The arm's park pose (rad, robot.toml arm.park_q): the first servo frame after the
    board's reset (its outputs are off until then), where the arm was left."""
    return np.clip(params.park_q, params.limits.lower, params.limits.upper)


class HardwareStation:
    """The real robot: `board` (its driver: `codec`, `link`, `set_servo_counts`,
    `set_speed`, `stop`, `last_frame`) drives the servos and the base, `camera` is a frame source
    (`read(timeout_s)` returning an object with color, depth_m, t and name, or None). The
    first servo frame holds `q0` (rad; default home): `park_pose`, where the arm was left
    when the board (its outputs off after the reset) gets its first frame, from which a move
    at the speed limit starts without a jump."""

    def __init__(self, board: Uno, params: RobotParams, camera, q0=None):
        self.board, self.params, self.camera = board, params, camera
        self.clock = board.link.clock
        self.frame_s = 1.0 / params.pca9685.frame_hz
        self.units = robot_parts(params)["actuators"].units
        q0 = params.home_q if q0 is None else np.asarray(q0, dtype=float)
        self._counts = board.codec.encode(q0)
        self._v = 0.0
        self._t0 = self.clock.now()
        self._send()

    def _send(self) -> None:
        self._next_send = self.clock.now() + self.frame_s
        self.board.set_servo_counts(self._counts)
        self.board.set_speed(self._v)

    def time(self) -> float:
        return self.clock.now() - self._t0

    def wait(self, dt: float) -> None:
        end = self.clock.now() + max(0.0, dt)
        while True:
            now = self.clock.now()
            if now >= end:
                return
            if now >= self._next_send:
                self._send()  # one frame per period, whatever the round trips took
            self.clock.sleep(max(0.0, min(self._next_send, end) - self.clock.now()))

    def read_frame(self) -> Frame:
        """The camera's next frame, stamped on the station's clock (a simulated camera's depth
        is rendered when first used, at that instant only). No frame within CAMERA_TIMEOUT_S:
        CameraTimeoutError; whatever the source raises: CameraLostError (the caller stops
        the car)."""
        try:
            f = self.camera.read(timeout_s=CAMERA_TIMEOUT_S)
        except Exception as e:  # whatever the source raises, the camera is gone
            raise CameraLostError(getattr(self.camera, "name", type(self.camera).__name__), str(e)) from None
        if f is None:
            raise CameraTimeoutError(CAMERA_TIMEOUT_S)
        if isinstance(f, Frame):  # a simulated camera's frame: its depth rendered on first use
            return Frame(f.color, self.time(), name=f.name, render_depth=lambda: f.depth_m, clock=self.time)
        return Frame(f.color, self.time(), f.depth_m, name=f.name)

    def command_servos(self, q) -> None:
        self.command_counts(self.board.codec.encode(np.asarray(q, dtype=float)))

    def command_counts(self, counts) -> None:
        self._counts = self.board.set_servo_counts(counts).counts

    def command_base(self, v: float) -> None:
        self._v = float(v)
        self.board.set_speed(self._v)

    def servo_echo(self) -> np.ndarray:
        return self.board.last_frame.q_commanded.copy()  # the first frame went out in __init__

    def joint_positions(self) -> None:
        """None: the Uno's hobby servos report no position."""
        return None

    def command_echo(self) -> CommandEcho:
        frame = self.board.last_frame
        return CommandEcho(frame.q_commanded.copy(), frame.counts.copy(), self.units)

    def halt(self) -> None:
        self._v = 0.0
        self.board.stop()
        self.board.set_servo_counts(self._counts)

    def close(self) -> None:
        """Nothing of its own: the handle closes the board and the camera."""
