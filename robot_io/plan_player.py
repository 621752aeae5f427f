"""Play a plan written by `pegbot plan --out` on the servos at 50 Hz, after checking it."""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np

from models import RobotParams

FRAME_S = 1.0 / 50.0
LIMIT_TOL_RAD = 1e-6
SPEED_TOL = 1.05  # finite differences of 100 Hz samples may exceed the exact peak a little


def check_plan(samples, params: RobotParams) -> list[str]:
    """Independent checks of a plan file's samples: the planner's verdict, joint limits,
    speeds (by finite differences), rest at both ends. Returns the problems found."""
    problems = []
    if not samples.feasible:
        problems.append("the plan file says it is not feasible (it failed the planner's verification)")
    lo, hi = params.limits.lower, params.limits.upper
    over = np.maximum(samples.q - hi, lo - samples.q).max()
    if over > LIMIT_TOL_RAD:
        problems.append(f"a joint leaves its range by {over:.4f} rad")
    v = np.abs(np.diff(samples.q, axis=0) / np.diff(samples.t)[:, None]).max(axis=0)
    vlim = params.velocity_limits()
    if np.any(v > vlim * SPEED_TOL):
        j = int(np.argmax(v / vlim))
        problems.append(
            f"{params.joint_names[j]} moves at {v[j]:.2f} rad/s, above its {vlim[j]:.2f} rad/s limit"
        )
    if np.abs(samples.qd[0]).max() > 1e-3 or np.abs(samples.qd[-1]).max() > 1e-3:
        problems.append("the plan does not start and end at rest")
    return problems


def servo_frames(samples) -> tuple[np.ndarray, np.ndarray]:
    """(t (s), q (rad)) at the 50 Hz servo frame rate, the last frame at the plan's end."""
    t = np.arange(samples.t[0], samples.t[-1], FRAME_S)
    t = np.append(t, samples.t[-1])
    return t, samples.q_at(t)


def play(samples, send: Callable[[np.ndarray], object], realtime: bool = True) -> int:
    """Send every frame through `send(q)` at its time; returns the number of frames."""
    t, q = servo_frames(samples)
    start = time.monotonic()
    for ti, qi in zip(t, q, strict=True):
        if realtime:
            delay = start + (ti - t[0]) - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        send(qi)
    return len(t)
