"""The station interface: what the mission drives, the same on every backend
(`pegbot.robot_io.sim`, `pegbot.robot_io.hardware`). Times in s on the station's own clock,
angles in rad, speeds in m/s; frames carry colour (BGR) and depth in m (0 = no return).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np


class Frame:
    """One camera frame: colour (H, W, 3) uint8 BGR, depth (H, W) m (0 = no return, None
    when the camera gave none), time t (s) on the station's clock.

    A simulated frame may render its depth only when first read (`render_depth`); reading
    it once the station's clock has moved on (`clock() != t`) is an error, because it would
    be another instant's depth."""

    def __init__(
        self,
        color: np.ndarray,
        t: float,
        depth_m: np.ndarray | None = None,
        *,
        name: str = "",
        render_depth: Callable[[], np.ndarray] | None = None,
        clock: Callable[[], float] | None = None,
    ):
        self.color, self.t, self.name = color, t, name
        self._depth, self._render, self._clock = depth_m, render_depth, clock

    @property
    def depth_if_read(self) -> np.ndarray | None:
        """The depth (m) if it was given or has been read, else None (never rendered here)."""
        return self._depth

    @property
    def depth_m(self) -> np.ndarray | None:
        if self._depth is None and self._render is not None:
            if self._clock is not None and self._clock() != self.t:
                raise RuntimeError(
                    f"the depth of the frame at t = {self.t:.3f} s was first read at "
                    f"t = {self._clock():.3f} s: read it before the station's clock advances"
                )
            self._depth = self._render()
        return self._depth


@dataclass(frozen=True)
class CommandEcho:
    """What the actuators were last told: the angles `q` (rad, after clamping and
    quantisation) and the same command in the actuators' own units, `raw` (`units` names
    them: "PCA9685 counts" for hobby servos on a PCA9685), in joint order."""

    q: np.ndarray
    raw: np.ndarray
    units: str


@runtime_checkable
class Station(Protocol):
    """A robot the mission can drive: simulated, real, or firmware in the loop."""

    def time(self) -> float:
        """The station's clock (s)."""

    def wait(self, dt: float) -> None:
        """Let `dt` seconds pass, the last commands held (and kept alive)."""

    def read_frame(self) -> Frame | None:
        """The latest camera frame (None when the camera has given none yet)."""

    def command_servos(self, q: np.ndarray) -> None:
        """Joint angles (4,) rad, clamped to the limits and quantised by the servo codec."""

    def command_counts(self, counts: np.ndarray) -> None:
        """The actuators' own units (PCA9685 counts, (4,) in joint order), clipped to the
        servos' safe range and sent as they are (a verified plan's frames: no angle is
        encoded again on the way)."""

    def command_base(self, v: float) -> None:
        """Car speed along its path (m/s, positive ahead), clamped by the motor model."""

    def servo_echo(self) -> np.ndarray:
        """The angles (4,) rad that the servos were last told, after clamping and quantisation."""

    def joint_positions(self) -> np.ndarray | None:
        """The joints' angles (4,) rad as the servos' own encoders read them now (a bus
        servo's present position: a gravity-loaded joint's droop included); None where the
        servos report no position (hobby servos on PWM)."""

    def command_echo(self) -> CommandEcho:
        """What the actuators were last told, in rad and in their own units."""

    def halt(self) -> None:
        """Stop the base at once; the arm holds where it is (what a fault or Ctrl-C calls)."""

    def close(self) -> None:
        """Release what the station holds; the handle that opened it calls this."""


def arm_angles(station: Station) -> np.ndarray:
    """The arm's angles (rad): as the servos' encoders read them where they do
    (`joint_positions`: a bus servo's droop in them), else as they were last told."""
    q = station.joint_positions()
    return station.servo_echo() if q is None else q


class StationWrapper:
    """A station that passes every call of the interface through to `inner` (subclasses
    watch some of them: a recorder, a live view). Nothing else of the inner station shows
    through."""

    def __init__(self, inner: Station):
        self._station = inner

    @property
    def units(self) -> str:
        """The actuators' own units (CommandEcho.units)."""
        return self._station.units

    def time(self) -> float:
        return self._station.time()

    def wait(self, dt: float) -> None:
        self._station.wait(dt)

    def read_frame(self) -> Frame | None:
        return self._station.read_frame()

    def command_servos(self, q: np.ndarray) -> None:
        self._station.command_servos(q)

    def command_counts(self, counts: np.ndarray) -> None:
        self._station.command_counts(counts)

    def command_base(self, v: float) -> None:
        self._station.command_base(v)

    def servo_echo(self) -> np.ndarray:
        return self._station.servo_echo()

    def joint_positions(self) -> np.ndarray | None:
        return self._station.joint_positions()

    def command_echo(self) -> CommandEcho:
        return self._station.command_echo()

    def halt(self) -> None:
        self._station.halt()

    def close(self) -> None:
        self._station.close()
