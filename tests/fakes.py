"""A station without Drake, for the mission's phases: the arm stands at the angles its
quantised commands stand for, the car moves at the speed it was told (beyond the motors'
dead zone), and the camera sees the target board drawn by `perception.synthetic` where the
scenario puts it (or nothing, once blinded). Times in s, lengths in m, angles in rad."""

from __future__ import annotations

import numpy as np

from pegbot.models import RobotParams
from pegbot.models.board import load_board
from pegbot.models.scenario import Scenario
from pegbot.models.servo_codec import ServoCodec
from pegbot.perception.synthetic import ViewOptions, render_view
from pegbot.planning.kinematics import ArmKinematics
from pegbot.robot_io.station import CommandEcho, Frame

GREY = 128  # a blind camera's frame


class FakeStation:
    """The Station interface on plain numpy (see the module). `sent` keeps every command:
    ("counts", counts), ("base", v), ("halt",)."""

    units = "PCA9685 counts"

    def __init__(self, params: RobotParams, scenario: Scenario | None = None, q0=None):
        self.params, self.scenario = params, scenario or Scenario()
        self.codec = ServoCodec.from_params(params)
        self.kin = ArmKinematics.from_params(params)
        self.board = load_board()
        self.t, self.v = 0.0, 0.0
        self.car_x = self.scenario.car_start_x
        self.blind = False
        self.sent: list[tuple] = []
        self.frames_read = 0
        self.closed = False
        self.command_servos(params.home_q if q0 is None else q0)

    def X_WB(self) -> np.ndarray:
        """The arm's base B in W: the car at `car_x` on the path, heading along +x."""
        X = np.eye(4)
        X[:3, 3] = [self.car_x, 0.0, 0.0]
        X[:3, 3] += self.params.p_CarB
        return X

    def X_WC(self) -> np.ndarray:
        return self.X_WB() @ self.kin.fk(self.q) @ self.params.camera.X_EC

    def time(self) -> float:
        return self.t

    def wait(self, dt: float) -> None:
        dt = max(0.0, dt)
        if abs(self.v) >= self.params.motors.dead_zone_m_s:
            self.car_x += self.v * dt
        self.t += dt

    def read_frame(self) -> Frame:
        self.frames_read += 1
        intr = self.params.camera.intrinsics
        X_CH = np.linalg.solve(self.X_WC(), self.scenario.X_WH())
        if self.blind or X_CH[2, 3] <= 0.0:
            color = np.full((intr.height, intr.width, 3), GREY, np.uint8)
            return Frame(color, self.t, np.zeros((intr.height, intr.width)), name="fake")
        view = render_view(intr, self.board, X_CH, ViewOptions(supersample=1))
        return Frame(view.color, self.t, view.depth_m, name="fake")

    def command_servos(self, q) -> None:
        self.command_counts(self.codec.encode(np.asarray(q, dtype=float)))

    def command_counts(self, counts) -> None:
        self.counts = self.codec.clip_counts(np.asarray(counts, dtype=float))
        self.q = self.codec.decode(self.counts)
        self.sent.append(("counts", self.counts.copy()))

    def command_base(self, v: float) -> None:
        m = self.params.motors
        self.v = float(np.clip(v, -m.max_speed_m_s, m.max_speed_m_s))
        self.sent.append(("base", self.v))

    def servo_echo(self) -> np.ndarray:
        return self.q.copy()

    def joint_positions(self) -> None:
        return None

    def command_echo(self) -> CommandEcho:
        return CommandEcho(self.q.copy(), self.counts.copy(), self.units)

    def halt(self) -> None:
        self.v = 0.0
        self.sent.append(("halt",))

    def close(self) -> None:
        self.closed = True
