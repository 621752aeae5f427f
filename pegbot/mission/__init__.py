"""The mission: search, align, measure, plan, insert (open loop or the visual approach),
each a phase (`phases.py`) with its own config (`config.py`), run on any station
(`mission.py`). Its runs are `pegbot.runs`. Units: m, rad, s.

The names below are imported when first used: the configs alone (what the command line
reads to build its options) do not load the planner."""

_WHERE = {
    "MissionFailed": "pegbot.exceptions",
    "Mission": "pegbot.mission.mission",
    "MissionResult": "pegbot.mission.mission",
    **dict.fromkeys(
        ("AlignConfig", "MeasureConfig", "MissionConfig", "PlanConfig", "SearchConfig"),
        "pegbot.mission.config",
    ),
    "VisualApproachConfig": "pegbot.mission.config",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str):
    if name not in _WHERE:
        raise AttributeError(f"module 'pegbot.mission' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(_WHERE[name]), name)
