"""The mission: search, align, measure, plan, the visual approach, insert (`mission.py`,
`approach.py`), on any station. Its runs are `pegbot.runs`. Units: m, rad, s."""

from pegbot.mission.mission import Mission, MissionConfig, MissionFailed, MissionResult

__all__ = ["Mission", "MissionConfig", "MissionFailed", "MissionResult"]
