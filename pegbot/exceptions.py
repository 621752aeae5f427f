"""Errors of the application layer."""


class PegbotError(Exception):
    """Base of every error raised by `pegbot`; carries the exit status to use."""

    exit_status = 1


class UsageError(PegbotError):
    """A bad command-line argument or input file (exit status 2)."""

    exit_status = 2


class NewArmError(UsageError):
    """An arm of the packaged kind cannot be made from these lengths: from no search pose
    does its camera see the task's range (exit status 2)."""


class DeviceError(PegbotError):
    """A device (the board, the camera) is not there or does not answer (exit status 4)."""

    exit_status = 4
