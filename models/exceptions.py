"""Errors raised by the model loaders, and the base of every pegbot error.

Every package's errors derive from `PegbotError` (models' `ModelError`, planning's
`PlanningError`, perception's `PerceptionError`, robot_io's `RobotIOError`, the
application's `pegbot.exceptions`); each class carries the command line's exit status for
it, and `pegbot.cli.main` is the one place that turns an error into a line and that status.
"""

from __future__ import annotations

from pathlib import Path

EXIT_FAILED = 1  # the task did not succeed (a mission that did not insert the peg)
EXIT_USAGE = 2  # a bad argument or input file
EXIT_UNREACHABLE = 3  # the robot cannot do what was asked (out of reach, no feasible plan)
EXIT_DEVICE = 4  # a device (the board, a camera) is not there or does not answer


class PegbotError(Exception):
    """Base of every error pegbot raises; `exit_status` is the command line's for it."""

    exit_status = EXIT_FAILED


class ModelError(PegbotError):
    """Base of every error raised by `models`: a bad robot or input file (exit 2)."""

    exit_status = EXIT_USAGE


class ParameterError(ModelError):
    """A parameter file is missing a key, has an unknown key or a wrong value.

    Attributes:
        file: the file that was read.
        key: the dotted key at fault, e.g. ``servos.yaw.channel``.
        reason: what is wrong and what to do.
    """

    def __init__(self, file: Path | str, key: str, reason: str):
        self.file = Path(file)
        self.key = key
        self.reason = reason
        super().__init__(f"{self.file}: key '{key}': {reason}")


class ModelFileError(ModelError):
    """A model file (URDF, TOML) cannot be read or parsed."""

    def __init__(self, file: Path | str, reason: str):
        self.file = Path(file)
        self.reason = reason
        super().__init__(f"{self.file}: {reason}")


class CalibrationMismatchError(ModelError):
    """A calibration file is not this robot's to read: made for another robot, or made in
    simulation and given to a command that drives the real one.

    Attributes:
        file: the calibration file.
        made_for: the robot it says it was made for (None: a file from before calibrations
            named their robot).
        robot: the robot the command drives.
        source: where it was made ("simulation", or the port it was measured on).
        reason: what is wrong and what to do.
    """

    def __init__(self, file: Path | str, made_for: str | None, robot: str, source: str | None, reason: str):
        self.file = Path(file)
        self.made_for, self.robot, self.source, self.reason = made_for, robot, source, reason
        super().__init__(f"{self.file}: {reason}")


class UnknownRobotError(ModelError):
    """`--robot NAME` names no packaged robot.

    Attributes:
        name: the name given.
        known: the packaged robots' names.
    """

    def __init__(self, name: str, known: list[str]):
        self.name, self.known = name, list(known)
        super().__init__(
            f"no packaged robot named {name!r} (there are: {', '.join(self.known)}); "
            "a robot of your own: --params DIR/robot.toml"
        )
