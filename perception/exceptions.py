"""Errors raised by `perception`. "No target in view" is a result, never an error."""

from __future__ import annotations

from pathlib import Path

from pegbot.models.exceptions import EXIT_DEVICE, EXIT_USAGE, PegbotError


class PerceptionError(PegbotError):
    """Base of every error raised by `perception`: a bad image or recording (exit 2)."""

    exit_status = EXIT_USAGE


class ImageReadError(PerceptionError):
    """An image file cannot be read, or is not what was expected (size, bit depth)."""

    def __init__(self, path: Path | str, reason: str):
        self.path = Path(path)
        self.reason = reason
        super().__init__(f"{path}: {reason}")


class CameraError(PerceptionError):
    """A camera source cannot deliver frames (missing driver, unplugged, timeout)."""

    exit_status = EXIT_DEVICE


class CameraUnavailableError(CameraError):
    """The camera is not there or will not start (unplugged, busy, USB 2): a device's
    failure, not a bad input."""
