"""The mission and its runs: search, align, measure, plan, the visual approach, insert
(`mission.py`, `approach.py`), on the real robot (`robot_run.py`) and in simulation with its
judge's report (`sim_run.py`), and the run log (`runlog.py`). Units: m, rad, s."""

from pegbot.mission.mission import Mission, MissionConfig, MissionFailed, MissionResult

__all__ = ["Mission", "MissionConfig", "MissionFailed", "MissionResult"]
