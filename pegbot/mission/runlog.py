"""The run log: one JSON object per line, written and flushed as the run goes, so that an
interrupted run loses nothing. Times in s, lengths in m."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np


def _plain(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_plain(v) for v in x]
    if isinstance(x, Path):
        return str(x)
    return x


class RunLog:
    """Append-only JSONL log; `path=None` keeps the records in memory only."""

    def __init__(self, path: Path | str | None = None):
        self.records: list[dict] = []
        self._f = None
        if path is not None:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            self._f = open(path, "a", buffering=1)  # noqa: SIM115  (kept open for the run)

    def write(self, event: str, **fields) -> dict:
        rec = {"event": event, "wall_time": time.time(), **_plain(fields)}
        self.records.append(rec)
        if self._f is not None:
            self._f.write(json.dumps(rec) + "\n")
            self._f.flush()
            os.fsync(self._f.fileno())
        return rec

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None
