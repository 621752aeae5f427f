"""The hardware station: the real robot behind the same ports as the simulated one.

`HardwareInterface` is a Drake system with the station's ports (robot_io.ports): at the
servo frame rate (50 Hz) it sends the servo command and the base command to the Uno (the
base command doubles as the keep-alive the firmware's 500 ms watchdog needs), and it
serves the camera's frames from a frame source (the RealSense, or a folder of images).
`HardwareMissionStation` is the same robot behind the mission's interface.
"""

from __future__ import annotations

import time

import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import BasicVector, DiagramBuilder, LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageRgba8U

from models import RobotParams
from robot_io import ports
from robot_io.drivers import Uno

FRAME_S = 1.0 / 50.0


def _to_drake(color: np.ndarray | None, depth: np.ndarray | None, w: int, h: int):
    c = ImageRgba8U(w, h)
    d = ImageDepth32F(w, h)
    if color is not None:
        c.mutable_data[..., :3] = color[..., ::-1]
        c.mutable_data[..., 3] = 255
    if depth is not None:
        d.mutable_data[..., 0] = depth.astype(np.float32)
    return c, d


class HardwareInterface(LeafSystem):
    """Inputs servo_command (4, rad), base_velocity (1, m/s); outputs servo_command_echo
    (4, rad: what the servos were last told), color_image, depth_image (m)."""

    def __init__(self, uno: Uno, params: RobotParams, camera=None, q0: np.ndarray | None = None):
        super().__init__()
        self.uno, self.params, self.camera = uno, params, camera
        q0 = params.home_q if q0 is None else np.asarray(q0, dtype=float)
        self._echo = uno.mapper.frame(q0).q_quantised
        self._servo = self.DeclareVectorInputPort(ports.SERVO_COMMAND, BasicVector(q0))
        self._base = self.DeclareVectorInputPort(ports.BASE_VELOCITY, BasicVector([0.0]))
        self.DeclarePeriodicPublishEvent(FRAME_S, 0.0, self._send)
        self.DeclareVectorOutputPort(
            ports.SERVO_COMMAND_ECHO, 4, lambda ctx, out: out.SetFromVector(self._echo)
        )
        intr = params.camera.intrinsics
        self._w, self._h = intr.width, intr.height
        self.DeclareAbstractOutputPort(
            ports.COLOR_IMAGE, lambda: Value(ImageRgba8U(self._w, self._h)), self._color
        )
        self.DeclareAbstractOutputPort(
            ports.DEPTH_IMAGE, lambda: Value(ImageDepth32F(self._w, self._h)), self._depth
        )
        self._frame = None

    def _send(self, context):
        frame = self.uno.set_servos(self._servo.Eval(context))
        self._echo = frame.q_quantised
        self.uno.set_speed(float(self._base.Eval(context)[0]))

    def _grab(self):
        if self.camera is not None:
            self._frame = self.camera.read(timeout_s=1.0) or self._frame
        return self._frame

    def _color(self, context, output):
        f = self._grab()
        output.set_value(_to_drake(None if f is None else f.color, None, self._w, self._h)[0])

    def _depth(self, context, output):
        f = self._frame or self._grab()
        output.set_value(_to_drake(None, None if f is None else f.depth_m, self._w, self._h)[1])


def build_hardware_station(uno: Uno, params: RobotParams, camera=None):
    """A diagram exporting the station's ports, driving the real robot."""
    builder = DiagramBuilder()
    hw = builder.AddSystem(HardwareInterface(uno, params, camera))
    hw.set_name("hardware")
    for name in (ports.SERVO_COMMAND, ports.BASE_VELOCITY):
        builder.ExportInput(hw.GetInputPort(name), name)
    for name in (ports.SERVO_COMMAND_ECHO, ports.COLOR_IMAGE, ports.DEPTH_IMAGE):
        builder.ExportOutput(hw.GetOutputPort(name), name)
    return builder.Build()


class HardwareMissionStation:
    """The real robot behind the mission's interface, on the wall clock: every wait keeps
    sending servo frames and base commands at 50 Hz."""

    def __init__(self, uno: Uno, params: RobotParams, camera):
        self.uno, self.params, self.camera = uno, params, camera
        self._q = params.home_q.copy()
        self._v = 0.0
        self._t0 = time.monotonic()
        self._frame = None
        self._send()

    def _send(self) -> None:
        self.uno.set_servos(self._q)
        self.uno.set_speed(self._v)

    def time(self) -> float:
        return time.monotonic() - self._t0

    def wait(self, dt: float) -> None:
        end = time.monotonic() + max(0.0, dt)
        while True:
            now = time.monotonic()
            if now >= end:
                return
            time.sleep(min(FRAME_S, end - now))
            self._send()

    def read_frame(self):
        frame = self.camera.read(timeout_s=1.0)
        if frame is not None:
            self._frame = frame
        return self._frame

    def command_servos(self, q) -> None:
        self._q = np.asarray(q, dtype=float)
        self.uno.set_servos(self._q)

    def command_base(self, v: float) -> None:
        self._v = float(v)
        self.uno.set_speed(self._v)

    def servo_echo(self) -> np.ndarray:
        f = self.uno.last_frame
        return self._q.copy() if f is None else f.q_quantised.copy()

    def stop(self) -> None:
        self._v = 0.0
        self.uno.stop()
        self.uno.set_servos(self.servo_echo())
