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
