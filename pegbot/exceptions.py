"""Errors of the application layer."""


class PegbotError(Exception):
    """Base of every error raised by `pegbot`; carries the exit status to use."""

    exit_status = 1


class UsageError(PegbotError):
    """A bad command-line argument or input file (exit status 2)."""

    exit_status = 2
