"""pegbot's log lines. The library logs under `pegbot.*` (Python's logging): every run-log
record at info level (`pegbot.runlog`), a command's notes and warnings at warning level.
The command line shows warnings by default, info lines with -v (each phase of a run as it
goes), debug lines with -vv, errors only with -q; Drake's own lines only with -vv."""

from __future__ import annotations

import logging
import sys

LOGGER = "pegbot"


class _CommandFormat(logging.Formatter):
    """`pegbot COMMAND: message`, the command line's own form (the logger `pegbot.COMMAND`)."""

    def format(self, record: logging.LogRecord) -> str:
        who = record.name.replace(".", " ", 1)
        label = getattr(record, "label", None) or record.levelname.lower()
        level = "" if record.levelno == logging.INFO else f"{label}: "
        return f"{who}: {level}{record.getMessage()}"


def level_of(verbosity: int) -> int:
    """The level shown at a verbosity: -1 (-q) errors, 0 warnings, 1 (-v) info, 2+ debug."""
    return {-1: logging.ERROR, 0: logging.WARNING, 1: logging.INFO}.get(
        verbosity, logging.DEBUG if verbosity > 1 else logging.ERROR
    )


def configure(verbosity: int = 0) -> None:
    """Show pegbot's log lines on stderr at `verbosity` (see `level_of`), and Drake's at
    warning level (info at 2 and above)."""
    logger = logging.getLogger(LOGGER)
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(_CommandFormat())
    logger.handlers[:] = [handler]
    logger.setLevel(level_of(verbosity))
    logger.propagate = False
    logging.getLogger("drake").setLevel(logging.INFO if verbosity > 1 else logging.WARNING)


def note(command: str, message: str) -> None:
    """A command's note for its user: `pegbot COMMAND: note: message`, at warning level
    (hidden by -q)."""
    logging.getLogger(f"{LOGGER}.{command}" if command else LOGGER).warning(message, extra={"label": "note"})
