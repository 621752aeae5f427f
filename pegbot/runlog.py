"""The run log: one JSON object per line, written and flushed as the run goes, so that an
interrupted run loses nothing. Times in s, lengths in m."""

from __future__ import annotations

import json
import logging
import os
import time
from pathlib import Path

import numpy as np

_log = logging.getLogger("pegbot.runlog")
LOG_LEVEL = {"info": 20, "warn": 30, "error": 40}  # rcl_interfaces/msg/Log's levels


def plain(x):
    """`x` with numpy arrays and scalars and paths made JSON-ready (lists, floats, str)."""
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, dict):
        return {k: plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [plain(v) for v in x]
    if isinstance(x, Path):
        return str(x)
    return x


def log_line(rec: dict) -> tuple[int, str]:
    """A run-log record as a log view shows it: its level (an ending that failed: error; a
    record with a reason or a fault: warn) and one line, the event then its fields."""
    fields = {k: v for k, v in rec.items() if k not in ("event", "wall_time")}

    def fmt(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        if isinstance(v, list | tuple):
            return "[" + ", ".join(fmt(x) for x in v) + "]"
        return str(v)

    level = "info"
    if rec.get("success") is False:
        level = "error"
    elif rec.get("reason") or any(w in str(rec.get("event")) for w in ("fault", "lost", "fail")):
        level = "warn"
    return LOG_LEVEL[level], " ".join([str(rec.get("event")), *(f"{k}={fmt(v)}" for k, v in fields.items())])


class RunLog:
    """Append-only JSONL log; `path=None` keeps the records in memory only. With
    `deferred`, nothing is written until `begin()` (the run has started: the board answered),
    so that a run that never started leaves no file behind."""

    def __init__(self, path: Path | str | None = None, deferred: bool = False):
        self.records: list[dict] = []
        self.listeners: list = []  # each called with every record as it is written
        self._f = None
        self._path = None if path is None else Path(path)
        if self._path is not None and not deferred:
            self.begin()

    def begin(self) -> None:
        """Open the file (its folder made) and write what was recorded so far."""
        if self._path is None or self._f is not None:
            return
        self._path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self._path, "a", buffering=1)  # noqa: SIM115  (kept open for the run)
        for rec in self.records:
            self._f.write(json.dumps(rec) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def write(self, event: str, **fields) -> dict:
        rec = {"event": event, "wall_time": time.time(), **plain(fields)}
        self.records.append(rec)
        if _log.isEnabledFor(logging.INFO):
            _log.info(log_line(rec)[1])
        for listener in self.listeners:
            listener(rec)
        if self._f is not None:
            self._f.write(json.dumps(rec) + "\n")
            self._f.flush()
            os.fsync(self._f.fileno())
        return rec

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None
