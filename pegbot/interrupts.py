"""Interrupts that lose nothing: SIGINT, SIGTERM and SIGHUP each raise `Interrupted` (a
KeyboardInterrupt, so every `finally` runs: a recording is finished, a journal synced, a
robot stopped) and a command exits 128 + the signal's number. A file being finished is
`shielded`: a signal that comes then waits until the file is whole. What a run kept is
`kept(...)`, for the command's one closing line."""

from __future__ import annotations

import signal
import threading
from contextlib import contextmanager
from pathlib import Path

SIGNALS = (signal.SIGINT, signal.SIGTERM, signal.SIGHUP)

_shield_depth = 0
_deferred: int | None = None
_kept: list[tuple[str, Path, str]] = []


class Interrupted(KeyboardInterrupt):
    """The command was asked to stop by signal `signum`; `exit_status` is 128 + signum."""

    def __init__(self, signum: int = signal.SIGINT):
        self.signum = int(signum)
        super().__init__(signal.Signals(self.signum).name)

    @property
    def exit_status(self) -> int:
        return 128 + self.signum


def _handler(signum, frame) -> None:
    global _deferred
    if _shield_depth:
        _deferred = signum
        return
    raise Interrupted(signum)


def install() -> None:
    """Make SIGINT, SIGTERM and SIGHUP raise `Interrupted` in the main thread (a signal
    that the shell set to be ignored, as `nohup` does with SIGHUP, stays ignored)."""
    for s in SIGNALS:
        if signal.getsignal(s) is not signal.SIG_IGN:
            signal.signal(s, _handler)


@contextmanager
def shielded():
    """Finish what is inside whole: a signal that comes meanwhile is raised after it. Also
    what takes a lock in the main thread (a bounded queue's put): `Interrupted` raised
    between a lock's acquire and the block that releases it would leave it held, and the
    thread that needs it (a recorder's) waiting for ever. Only the main thread runs the
    handlers, so elsewhere there is nothing to shield."""
    global _shield_depth, _deferred
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    _shield_depth += 1
    try:
        yield
    finally:
        _shield_depth -= 1
        if _shield_depth == 0 and _deferred is not None:
            signum, _deferred = _deferred, None
            signal.raise_signal(signum)  # handled again, in the main thread, now unshielded


def exit_status(e: KeyboardInterrupt) -> int:
    """128 + the signal's number (130 for a plain KeyboardInterrupt: Ctrl-C)."""
    return e.exit_status if isinstance(e, Interrupted) else 128 + signal.SIGINT


def kept(what: str, path: Path | str, note: str = "") -> None:
    """Note a file the run finished and left (for the line an interrupted command prints),
    with `note` saying what it holds or how to go on."""
    _kept.append((what, Path(path), note))


def interrupted_line(command: str, e: KeyboardInterrupt) -> str:
    """`pegbot CMD: interrupted (SIGTERM); kept: ...` naming each file the run kept."""
    name = signal.Signals(exit_status(e) - 128).name
    files = "; ".join(f"{what} {path}" + (f" ({note})" if note else "") for what, path, note in _kept)
    return f"pegbot {command}: interrupted ({name}); " + (f"kept: {files}" if files else "nothing written")


__all__ = ["Interrupted", "exit_status", "install", "interrupted_line", "kept", "shielded"]
