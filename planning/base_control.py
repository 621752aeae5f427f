"""Base alignment: the seed's proportional controller on the target's offset, fixed.

The offset is signed, along the car's path (m, positive: the car must drive ahead): the
distance the car must move for the hole's axis to cross the arm's yaw axis, which is
where the radial-only tool can follow it. Fixes over the seed: a symmetric dead band
(the seed tested -x < 10 only), saturation, a minimum speed above the motors' dead zone,
a search speed while no target has been seen, and a stop when the target has been lost
for longer than a timeout.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pegbot.models.params import BaseControlSpec, MotorSpec, OmniBaseSpec


def along_path_offset(p_BH: np.ndarray, axis_B: np.ndarray) -> float:
    """How far (m) the car must move along +x_B for the hole's axis line to cross the yaw
    axis. For a board facing the path squarely it is the hole's x in B."""
    ax, ay = float(axis_B[0]), float(axis_B[1])
    if abs(ay) < 1e-9:
        raise ValueError("the hole's axis is parallel to the path: no stop puts it through the yaw axis")
    return float(p_BH[0] - p_BH[1] * ax / ay)


def holonomic_goal_B(p_BH: np.ndarray, axis_B: np.ndarray, hole_distance_m: float) -> np.ndarray:
    """Where (x, y in B, m) a holonomic base must bring the arm's yaw axis: on the hole's
    axis line (made horizontal), `hole_distance_m` (m) out from the mouth."""
    a = np.array([float(axis_B[0]), float(axis_B[1])])
    n = float(np.hypot(*a))
    if n < 1e-9:
        raise ValueError("the hole's axis is vertical: no place on the floor faces it")
    return np.asarray(p_BH, float)[:2] - hole_distance_m * a / n


def base_offsets(p_BH: np.ndarray, axis_B: np.ndarray, spec: BaseControlSpec) -> tuple[float, float]:
    """How far (m) the base must move ahead (+x_B) and to the left (+y_B) for the arm to
    insert: a base on its path, ahead until the hole's axis crosses the yaw axis
    (`along_path_offset`), 0 sideways; a holonomic base (`spec.hole_distance_m` > 0), to
    `holonomic_goal_B`. ValueError where no such place is."""
    if spec.hole_distance_m > 0:
        gx, gy = holonomic_goal_B(p_BH, axis_B, spec.hole_distance_m)
        return float(gx), float(gy)
    return along_path_offset(p_BH, axis_B), 0.0


@dataclass
class BaseCommand:
    """A speed command and why: m/s along the path (positive ahead), or a holonomic base's
    twist (vx, vy m/s in B, wz rad/s)."""

    v: float | np.ndarray
    mode: str  # "search", "align", "stopped", "lost"
    offset_m: float | None = None


class BaseController:
    """Stateful: remembers when the target was last seen."""

    def __init__(self, spec: BaseControlSpec):
        self.spec = spec
        self.seen_once = False
        self.last_seen_t: float | None = None

    def command(self, offset_m: float | None, t: float, sideways_m: float | None = None) -> BaseCommand:
        """Speed (m/s) for the offset just measured (None: no target in this frame) at time t
        (s); a holonomic base (`spec.hole_distance_m` > 0) given `sideways_m` (m,
        `base_offsets`'), the twist (vx, vy m/s, 0) along the offsets' vector, its speed by
        the same law on their length (a base on its path leaves `sideways_m` out)."""
        s = self.spec
        holonomic = s.hole_distance_m > 0 and sideways_m is not None
        if holonomic and offset_m is not None and math.isfinite(offset_m):
            e = float(math.hypot(offset_m, sideways_m))
            cmd = self.command(e, t)
            if cmd.mode != "align":
                return BaseCommand(0.0, cmd.mode, offset_m)
            return BaseCommand(np.array([offset_m, sideways_m, 0.0]) * (cmd.v / e), "align", offset_m)
        if offset_m is None or not math.isfinite(offset_m):
            if not self.seen_once:
                return BaseCommand(s.search_speed_m_s, "search")
            if self.last_seen_t is not None and t - self.last_seen_t > s.lost_timeout_s:
                return BaseCommand(0.0, "lost")
            return BaseCommand(0.0, "stopped")  # hold still until the target is seen again
        self.seen_once = True
        self.last_seen_t = t
        if abs(offset_m) < s.dead_band_m:
            return BaseCommand(0.0, "stopped", offset_m)
        v = min(s.max_speed_m_s, max(s.min_speed_m_s, s.gain_per_s * abs(offset_m)))
        return BaseCommand(math.copysign(v, offset_m), "align", offset_m)


@dataclass(frozen=True)
class PathLag:
    """How a base follows a speed command along its path: top speed and dead zone (m/s),
    its lag driven and when the command is cut (s); a MotorSpec's figures for tracks."""

    max_speed_m_s: float
    dead_zone_m_s: float
    time_constant_s: float
    coast_time_constant_s: float


def omni_path_lag(omni: OmniBaseSpec) -> PathLag:
    """An omniwheel base driven ahead (vx alone): its top speed; no motion until the fastest
    wheel (|cos a| of the speed at its rim) leaves its servo's dead band; each wheel's servo
    lags the same way driven and braked."""
    rim_share = float(np.max(np.abs(np.cos(omni.wheel_angles_rad))))
    dead_zone = omni.wheel_dead_band_rad_s * omni.wheel_radius_m / rim_share
    tau = omni.wheel_time_constant_s
    return PathLag(omni.max_speed_m_s, dead_zone, tau, tau)


def path_lag(params) -> MotorSpec | PathLag:
    """The robot's base along its path: its tracks' motors, or its omniwheels'."""
    return params.motors if params.motors is not None else omni_path_lag(params.omni)


def pulse_travel_m(speed_m_s: float, duration_s: float, motors: MotorSpec | PathLag) -> float:
    """How far (m) the car rolls for a speed command held `duration_s` (s) then cut, by the
    motors' first-order lags (driven, then coasting): 0 inside their dead zone."""
    v = min(abs(speed_m_s), motors.max_speed_m_s)
    if v < motors.dead_zone_m_s or duration_s <= 0:
        return 0.0
    tau, tau_c = motors.time_constant_s, motors.coast_time_constant_s
    rise = 1.0 - math.exp(-duration_s / tau)
    return math.copysign(v * (duration_s - tau * rise) + v * rise * tau_c, speed_m_s)


@dataclass(frozen=True)
class Nudge:
    """A short drive of the tracks: `speed_m_s` (m/s, signed) held `duration_s` (s), which
    should roll the car `expected_m` (m)."""

    speed_m_s: float
    duration_s: float
    expected_m: float


def nudge_for(
    distance_m: float, duration_s: float, motors: MotorSpec | PathLag, spec: BaseControlSpec
) -> Nudge:
    """The pulse of `duration_s` (s) that rolls the car nearest `distance_m` (m, signed):
    its speed between the smallest that moves the car and the alignment's top speed (the
    travel grows linearly with the speed above the dead zone)."""
    per_speed = pulse_travel_m(motors.max_speed_m_s, duration_s, motors) / motors.max_speed_m_s
    lo = max(spec.min_speed_m_s, motors.dead_zone_m_s)
    v = min(max(abs(distance_m) / per_speed, lo), spec.max_speed_m_s)
    v = math.copysign(v, distance_m)
    return Nudge(v, duration_s, pulse_travel_m(v, duration_s, motors))
