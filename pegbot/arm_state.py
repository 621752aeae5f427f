"""Where pegbot last left the arm, per serial port: the servo frame a one-shot command
sends first after opening the port.

Opening the Uno's port resets it (DTR): for the bootloader's second its servo outputs are
off and the arm hangs unpowered where it was; the first frame then drives each servo
there at once. Starting from the pose pegbot last commanded on that port (instead of the
park pose) keeps one `pegbot jog` after another from snapping the arm to park in
between. The record lives in `$XDG_STATE_HOME/pegbot/arm.json` (`~/.local/state/...`);
without one, or for another robot file, the park pose is used. Angles in rad.
"""

from __future__ import annotations

import json
import math
import os
import time
from pathlib import Path

import numpy as np

from pegbot.models import RobotParams


def state_file() -> Path:
    """`$XDG_STATE_HOME/pegbot/arm.json` (default `~/.local/state/pegbot/arm.json`)."""
    base = os.environ.get("XDG_STATE_HOME") or str(Path.home() / ".local" / "state")
    return Path(base) / "pegbot" / "arm.json"


def _read() -> dict:
    path = state_file()
    try:
        if not path.is_file():
            return {}
        data = json.loads(path.read_bytes().decode("utf-8"))
    except (OSError, ValueError, RecursionError):
        return {}  # a record that cannot be read is no record: the park pose is safe
    return data if isinstance(data, dict) else {}


def last_pose(port: str, params: RobotParams) -> np.ndarray | None:
    """The pose (rad) pegbot last commanded on `port` for this robot file, when it is a
    pose inside the joint limits; else None."""
    entry = _read().get(str(port))
    if not isinstance(entry, dict) or entry.get("robot") != str(params.file):
        return None
    q = entry.get("q_rad")
    if not (isinstance(q, list) and len(q) == len(params.joint_names)):
        return None
    if not all(isinstance(x, (int, float)) and math.isfinite(x) for x in q):
        return None
    q = np.array(q, dtype=float)
    return q if params.limits.contains(q) else None


def record_pose(port: str, params: RobotParams, q) -> None:
    """Record `q` (rad) as the pose pegbot left the arm in on `port`; written atomically,
    and a record that cannot be written is skipped (it only saves a move)."""
    data = _read()
    data[str(port)] = {
        "robot": str(params.file),
        "q_rad": [float(x) for x in q],
        "time": time.time(),
    }
    path = state_file()
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp.write_text(json.dumps(data))
        os.replace(tmp, path)
    except OSError:
        pass
    finally:
        tmp.unlink(missing_ok=True)
