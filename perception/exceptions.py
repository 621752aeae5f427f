"""Errors raised by `perception`. "No target in view" is a result, never an error."""

from __future__ import annotations

from pathlib import Path


class PerceptionError(Exception):
    """Base of every error raised by `perception`."""


class ImageReadError(PerceptionError):
    """An image file cannot be read, or is not what was expected (size, bit depth)."""

    def __init__(self, path: Path | str, reason: str):
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{path}: {reason}")


class CameraError(PerceptionError):
    """A camera source cannot deliver frames (missing driver, unplugged, timeout)."""


class CameraUnavailableError(CameraError):
    """The camera is not there or will not start (unplugged, busy, USB 2): a device's
    failure, not a bad input."""
