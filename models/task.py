"""The task's range: where a robot's board may stand (robot.toml's `[task]`; without it,
the packaged robot's). Lengths in m, angles in rad."""

from __future__ import annotations

import math
from dataclasses import dataclass

from pegbot.models.toml_table import FieldError, param

# The packaged robot's range: the board's face this far from the path (m), the hole this
# high above the floor (m), the board turned by this much (rad)
TASK_LATERAL_M = (0.22, 0.28)
TASK_HEIGHT_M = (0.12, 0.23)
TASK_YAW_RAD = (-0.17, 0.17)
MAX_TASK_M = 2.0  # no board of this task stands further from a small robot (m)


@dataclass(frozen=True)
class TaskSpec:
    """The board placements a robot's task covers: the hole's mouth `lateral_m` to the right
    of the path of the arm's yaw axis at the start (m), `height_m` above the floor (m), the
    board turned by `yaw_rad` about the vertical (rad); the built-in scenario's board at
    `default_lateral_m` and `default_height_m` (m), facing the path squarely. What `pegbot
    eval` draws from, what a search pose must see and a design must reach."""

    lateral_m: tuple[float, ...] = param("m", n=2, default=TASK_LATERAL_M)
    height_m: tuple[float, ...] = param("m", n=2, default=TASK_HEIGHT_M)
    yaw_rad: tuple[float, ...] = param("rad", n=2, default=TASK_YAW_RAD)
    default_lateral_m: float = param("m", positive=True, default=0.25)
    default_height_m: float = param("m", positive=True, default=0.15)

    def __post_init__(self):
        for name in ("lateral_m", "height_m", "yaw_rad"):
            object.__setattr__(self, name, tuple(float(x) for x in getattr(self, name)))
            lo, hi = getattr(self, name)
            if not lo <= hi:
                raise FieldError(name, f"must be [low, high], got [{lo}, {hi}]")
        for name in ("lateral_m", "height_m"):
            lo, hi = getattr(self, name)
            if not 0.0 < lo <= hi <= MAX_TASK_M:
                raise FieldError(name, f"must lie in (0, {MAX_TASK_M:g}] m (metres?), got [{lo}, {hi}]")
        if max(abs(y) for y in self.yaw_rad) >= math.pi / 2:
            raise FieldError("yaw_rad", f"must lie within +-pi/2 rad (facing the path): {self.yaw_rad}")
        for name, rng in (("default_lateral_m", self.lateral_m), ("default_height_m", self.height_m)):
            value = getattr(self, name)
            if not rng[0] <= value <= rng[1]:
                raise FieldError(name, f"{value} m lies outside the task's range {list(rng)} m")

    def corners(self) -> list[tuple[float, float, float]]:
        """The range's 8 corners (lateral m, height m, yaw rad)."""
        return [(lat, h, y) for lat in self.lateral_m for h in self.height_m for y in self.yaw_rad]

    def to_json(self) -> dict:
        return {k: list(v) if isinstance(v, tuple) else v for k, v in self.__dict__.items()}


__all__ = ["MAX_TASK_M", "TASK_HEIGHT_M", "TASK_LATERAL_M", "TASK_YAW_RAD", "TaskSpec"]
