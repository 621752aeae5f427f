"""Errors of the application layer (the family's base: `pegbot.models.exceptions`)."""

from pegbot.models.exceptions import EXIT_DEVICE, EXIT_USAGE, PegbotError

__all__ = ["PegbotError", "UsageError", "NewArmError", "DeviceError", "MissionFailed"]


class UsageError(PegbotError):
    """A bad command-line argument or input file (exit status 2)."""

    exit_status = EXIT_USAGE


class NewArmError(UsageError):
    """An arm of the packaged kind cannot be made from these lengths: from no search pose
    does its camera see the task's range (exit status 2)."""


class DeviceError(PegbotError):
    """A device (the board, the camera) is not there or does not answer (exit status 4)."""

    exit_status = EXIT_DEVICE


class MissionFailed(PegbotError):
    """The mission ended without inserting the peg: `reason` says why, `fields` carry the
    figures the run log keeps of it (exit status 1)."""

    def __init__(self, reason: str, **fields):
        self.reason = reason
        self.fields = fields
        super().__init__(reason)
