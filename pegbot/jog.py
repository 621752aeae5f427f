"""Jogging the arm one joint at a time through the station interface (the real robot, the
emulated Uno or the simulator): every target clamped to the joint limits, every move at no
more than the plan's speed limits (`pegbot.arm_motion`)."""

from __future__ import annotations

import math

import numpy as np

from pegbot.arm_motion import move_arm
from pegbot.models import RobotParams
from pegbot.models.params import ServoCalibration
from pegbot.models.servo_codec import ServoCodec

KEY_HELP = "1-4 joint, +/- step (or arrow keys), ]/[ step x2 / /2, d degrees/radians, q quit"
STEP_MIN_RAD, STEP_MAX_RAD = math.radians(0.05), math.radians(20.0)


def _pulse_words(pulse_us) -> str:
    """A status line's pulse, where the servo takes one (a bus servo takes steps)."""
    return "" if pulse_us is None else f"pulse {pulse_us:7.1f} us  "


class Jogger:
    """The arm held at `q` (rad) on `station`, moved one joint at a time."""

    def __init__(self, station, params: RobotParams, q_start):
        self.station, self.params = station, params
        self.codec = ServoCodec.from_params(params)
        self.q = self.codec.clamp(np.asarray(q_start, dtype=float))
        self.joint = 0
        self.step_rad = math.radians(1.0)
        self.degrees = True

    def joint_index(self, name: str) -> int:
        """The index of joint `name`; ValueError naming the joints otherwise."""
        if name not in self.params.joint_names:
            raise ValueError(f"no joint {name!r}; the joints are {list(self.params.joint_names)}")
        return self.params.joint_names.index(name)

    def move_to(self, q) -> np.ndarray:
        """Bring the arm to `q` (rad), clamped to the joint limits, at the speed limits."""
        target = self.codec.clamp(np.asarray(q, dtype=float))
        move_arm(self.station, self.params, target, q_from=self.q, settle_s=0.0)
        self.q = target
        return self.q

    def set_joint(self, j: int, value_rad: float) -> np.ndarray:
        q = self.q.copy()
        q[j] = value_rad
        return self.move_to(q)

    def nudge(self, steps: float) -> np.ndarray:
        """Move the selected joint by `steps` times the step (rad)."""
        return self.set_joint(self.joint, self.q[self.joint] + steps * self.step_rad)

    def state(self, j: int | None = None) -> dict:
        """Joint j (default: the selected one): its angle (rad), pulse (us; None for a bus
        servo, which takes steps) and count (the codec's: PCA9685 counts or steps)."""
        j = self.joint if j is None else j
        counts = self.codec.encode(self.q)
        cal = self.params.calibrations[j]
        us = cal.joint_to_pulse_us(self.q[j]) if isinstance(cal, ServoCalibration) else None
        return {
            "joint": self.params.joint_names[j],
            "channel": cal.channel,
            "q_rad": float(self.q[j]),
            "pulse_us": None if us is None else float(us),
            "count": int(counts[j]),
            "step_rad": self.step_rad,
        }

    def line(self) -> str:
        """One status line for the terminal."""
        s = self.state()
        if self.degrees:
            angle, step = f"{math.degrees(s['q_rad']):8.2f} deg", f"{math.degrees(self.step_rad):.2f} deg"
        else:
            angle, step = f"{s['q_rad']:8.4f} rad", f"{self.step_rad:.4f} rad"
        return (
            f"[{self.joint + 1}] {s['joint']:9s} {angle}  {_pulse_words(s['pulse_us'])}"
            f"count {s['count']:4d}  step {step}"
        )

    def key(self, k: str) -> bool:
        """Act on one key (see KEY_HELP); False on quit."""
        if k in ("q", "Q", "\x03", "\x04"):
            return False
        if k in ("1", "2", "3", "4"):
            self.joint = int(k) - 1
        elif k in ("+", "=", "UP"):
            self.nudge(+1)
        elif k in ("-", "_", "DOWN"):
            self.nudge(-1)
        elif k == "]":
            self.step_rad = min(STEP_MAX_RAD, 2 * self.step_rad)
        elif k == "[":
            self.step_rad = max(STEP_MIN_RAD, self.step_rad / 2)
        elif k in ("d", "D"):
            self.degrees = not self.degrees
        return True


def read_keys(stream):
    """Keys from `stream`: one character at a time, arrow keys' escape sequences as UP and
    DOWN, Enter as ENTER; ends at the end of the stream."""
    while True:
        c = stream.read(1)
        if not c:
            return
        if c == "\x1b":
            seq = stream.read(2)
            yield {"[A": "UP", "[B": "DOWN"}.get(seq, "")
        elif c in "\r\n":
            yield "ENTER"
        else:
            yield c


def interactive(jogger: Jogger, stream, out, on_enter=None, prompt: str = "") -> None:
    """The keyboard loop: a status line after every key, until q or the end of input, or
    until `on_enter(jogger)` (called on Enter) returns False. A terminal is put in raw mode
    (one key at a time) and restored."""
    import contextlib

    raw = contextlib.nullcontext()
    if hasattr(stream, "isatty") and stream.isatty():
        raw = _raw_terminal(stream)
    with raw:
        out.write(KEY_HELP + ("" if on_enter is None else ", Enter record") + "\r\n")
        out.write((prompt + "\r\n" if prompt else "") + jogger.line() + "\r\n")
        out.flush()
        for k in read_keys(stream):
            if k == "ENTER":
                if on_enter is not None and not on_enter(jogger):
                    break
                continue
            if not jogger.key(k):
                break
            out.write(jogger.line() + "\r\n")
            out.flush()


class _raw_terminal:
    def __init__(self, stream):
        self.fd = stream.fileno()

    def __enter__(self):
        import termios
        import tty

        self.saved = termios.tcgetattr(self.fd)
        tty.setcbreak(self.fd)
        return self

    def __exit__(self, *exc):
        import termios

        termios.tcsetattr(self.fd, termios.TCSADRAIN, self.saved)
        return False


__all__ = ["KEY_HELP", "Jogger", "interactive", "read_keys"]
