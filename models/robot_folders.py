"""The packaged robots: a folder each under `models/robots/` (its robot.toml, its URDFs
and what they name), found by the folder's name, which is the robot's name."""

from __future__ import annotations

from pathlib import Path

from pegbot.models.exceptions import UnknownRobotError
from pegbot.models.params import PACKAGED_ROBOT, ROBOTS_DIR, RobotParams, load_robot_params


def packaged_robots() -> list[str]:
    """The packaged robots' names, the default one first, then by name."""
    names = sorted(p.parent.name for p in ROBOTS_DIR.glob("*/robot.toml"))
    return sorted(names, key=lambda n: n != PACKAGED_ROBOT)


def robot_file(name: str = PACKAGED_ROBOT) -> Path:
    """The robot.toml of the packaged robot `name` (UnknownRobotError if there is none)."""
    path = ROBOTS_DIR / name / "robot.toml"
    if "/" in name or name.startswith(".") or not path.is_file():
        raise UnknownRobotError(name, packaged_robots())
    return path


def load_robot(name: str = PACKAGED_ROBOT) -> RobotParams:
    """The packaged robot `name`, as drawn (no calibration)."""
    return load_robot_params(robot_file(name))
