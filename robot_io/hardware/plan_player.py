"""Play a plan written by `pegbot plan --out` on the servos, after checking it: the PCA9685
counts it was verified with, at their frame times, exactly as they are in the file."""

from __future__ import annotations

import json
import time
from collections.abc import Callable

import numpy as np

from pegbot.models import RobotParams
from pegbot.models.servo_codec import ServoCodec

LIMIT_TOL_RAD = 1e-6
SPEED_TOL = 1.05  # finite differences of 100 Hz samples may exceed the exact peak a little


def check_plan(samples, params: RobotParams) -> list[str]:
    """Independent checks of a plan file: the planner's verdict, joint limits, speeds (by
    finite differences), rest at both ends, and servo frames that this robot's codec reads
    as the plan's angles (same calibration, counts in range, near the samples). Returns
    the problems found."""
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
    codec = ServoCodec.from_params(params)
    if json.loads(json.dumps(codec.describe())) != samples.codec:
        problems.append(
            "its servo frames were made for another servo calibration or PCA9685 clock than "
            f"{params.file}'s: plan it again with these parameters"
        )
        return problems
    counts = samples.frame_counts
    if np.any(counts < codec.count_min) or np.any(counts > codec.count_max):
        problems.append(f"a servo frame's counts leave the servos' range {codec.count_min}-{codec.count_max}")
    # the frames lead the plan by the servos' sag (at most the torque limit over the
    # stiffness) and their play, and are whole counts, each within a count of its floor or
    # ceil (the planner picks among those for the settled peg)
    one_count = np.abs(codec.decode(codec.count_min + 1) - codec.decode(codec.count_min))
    tol = (
        params.torque_limits() / params.servo.stiffness_nm_per_rad
        + 0.5 * params.servo.play_rad
        + 2 * one_count
    )
    dev = np.abs(codec.decode(counts) - samples.q_at(samples.frame_t))
    if np.any(dev > tol):
        j = int(np.argmax((dev / tol).max(axis=0)))
        problems.append(
            f"the servo frames stray from the plan's {params.joint_names[j]} angles by "
            f"{dev[:, j].max():.4f} rad (more than the servos' sag and play and two counts)"
        )
    return problems


def play(samples, send: Callable[[np.ndarray], object], realtime: bool = True) -> int:
    """Send every servo frame's counts (joint order, as `send(counts)`) at its time; returns
    the number of frames."""
    t = samples.frame_t
    start = time.monotonic()
    for ti, row in zip(t, samples.frame_counts, strict=True):
        if realtime:
            delay = start + (ti - t[0]) - time.monotonic()
            if delay > 0:
                time.sleep(delay)
        send(row)
    return len(t)
