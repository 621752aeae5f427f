"""Moving the arm through the station interface at no more than the plan's speed limits:
straight lines in joint space, one setpoint per servo frame."""

from __future__ import annotations

import numpy as np

from pegbot.models import RobotParams
from pegbot.models.servo_codec import ServoCodec


def joint_path(q_from, q_to, speed_rad_s: np.ndarray, frame_s: float) -> np.ndarray:
    """Setpoints (N, 4) rad from q_from to q_to (both included) one servo frame (s) apart,
    every joint at no more than `speed_rad_s` (4,) rad/s, all arriving together."""
    q_from, q_to = np.asarray(q_from, dtype=float), np.asarray(q_to, dtype=float)
    duration = float(np.max(np.abs(q_to - q_from) / np.asarray(speed_rad_s, dtype=float)))
    n = max(1, int(np.ceil(duration / frame_s)))
    s = np.linspace(0.0, 1.0, n + 1)[:, None]
    return q_from + s * (q_to - q_from)


def move_arm(
    station, params: RobotParams, q_to, q_from=None, settle_s: float = 0.3, speed_share: float = 1.0
):
    """Bring the arm to `q_to` (4,) rad, clamped to the joint limits, from `q_from` (default:
    the commanded angles the station echoes), at `speed_share` of the plan's speed limits;
    then wait `settle_s` (s). Returns the setpoint reached (rad)."""
    lo, hi = params.limits.lower, params.limits.upper
    q_to = np.clip(np.asarray(q_to, dtype=float), lo, hi)
    q_from = station.servo_echo() if q_from is None else np.asarray(q_from, dtype=float)
    frame_s = 1.0 / ServoCodec.from_params(params).frame_hz  # a servo frame: the board's or the bus's
    for q in joint_path(np.clip(q_from, lo, hi), q_to, speed_share * params.velocity_limits(), frame_s)[1:]:
        station.command_servos(q)
        station.wait(frame_s)
    station.wait(settle_s)
    return q_to
