"""The user's own folders that pegbot writes to: never a shared temporary folder (another
user could plant a file there first) and never the installed package (it may be
read-only)."""

from __future__ import annotations

import os
from pathlib import Path

CACHE_ENV = "PEGBOT_CACHE_DIR"


def cache_dir() -> Path:
    """Where builds and generated meshes go: $PEGBOT_CACHE_DIR, else $XDG_CACHE_HOME/pegbot,
    else ~/.cache/pegbot."""
    if os.environ.get(CACHE_ENV):
        return Path(os.environ[CACHE_ENV])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "pegbot"
