"""The mission: search, align, measure, plan, insert (open loop or the visual approach),
each a phase (`phases.py`) with its own config (`config.py`), run on any station
(`mission.py`). Its runs are `pegbot.runs`. Units: m, rad, s."""

from pegbot.exceptions import MissionFailed
from pegbot.mission.config import (
    AlignConfig,
    MeasureConfig,
    MissionConfig,
    PlanConfig,
    SearchConfig,
    VisualApproachConfig,
)
from pegbot.mission.mission import Mission, MissionResult

__all__ = [
    "AlignConfig",
    "MeasureConfig",
    "Mission",
    "MissionConfig",
    "MissionFailed",
    "MissionResult",
    "PlanConfig",
    "SearchConfig",
    "VisualApproachConfig",
]
