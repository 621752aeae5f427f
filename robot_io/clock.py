"""The clock the host's robot code runs on: the wall clock on the real robot, the
simulation's own under firmware in the loop (`robot_io.firmware_loop.loop`), so that the same serial
link, driver and station code time their replies, frames and watchdog feeding on either."""

from __future__ import annotations

import time
from typing import Protocol


class Clock(Protocol):
    def now(self) -> float:
        """Seconds on this clock (monotonic; the origin is arbitrary)."""

    def sleep(self, dt: float) -> None:
        """Let `dt` seconds pass on this clock."""

    def stamp(self) -> float:
        """The time (s) that logs record: since the epoch on the wall clock."""


class WallClock:
    """The machine's clock: `time.monotonic` for intervals, `time.time` for log stamps."""

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, dt: float) -> None:
        if dt > 0:
            time.sleep(dt)

    def stamp(self) -> float:
        return time.time()


WALL = WallClock()
