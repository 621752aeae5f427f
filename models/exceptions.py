"""Errors raised by the model loaders."""

from __future__ import annotations

from pathlib import Path


class ModelError(Exception):
    """Base of every error raised by `models`."""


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
