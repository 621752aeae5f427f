"""What a result was made with: the pegbot version and commit, the Python, Drake and the
machine, as recordings and sweep reports name them."""

from __future__ import annotations

import functools
import os
import platform
import subprocess
from pathlib import Path


@functools.cache
def commit() -> str:
    """The checkout's commit pegbot runs from, asked of git once a process (a sweep's
    worker records many episodes)."""
    try:
        here = Path(__file__).resolve().parent
        found = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        found = ""
    return found or "unknown (not a git checkout)"


def machine() -> str:
    """The machine in a few words: its OS, architecture and core count."""
    return f"{platform.system()} {platform.machine()}, {os.cpu_count()} cores"


def provenance() -> dict:
    """The pegbot version and commit, the Python, Drake and the machine."""
    from pegbot import __version__
    from pegbot.models.drake_compat import drake_version

    return {
        "pegbot": __version__,
        "commit": commit(),
        "python": platform.python_version(),
        "drake": drake_version(),
        "machine": machine(),
    }
