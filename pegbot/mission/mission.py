"""The mission: search -> align -> measure -> plan -> insert -> done, or failed with a
reason: a short loop over its phases (`pegbot.mission.phases`), the same on every station
(`pegbot.robot_io.station.Station`). Times in s (the station's clock), lengths in m, angles
in rad. Every phase has a timeout; every phase's start, end and key numbers go to the run
log as they happen.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pegbot.exceptions import MissionFailed
from pegbot.mission.config import MissionConfig
from pegbot.mission.context import MissionContext, MissionState
from pegbot.mission.phases import Align, Measure, OpenLoopInsert, Plan, Reacquire, Search, VisualInsert
from pegbot.mission.sighting import Sighting
from pegbot.models import RobotParams
from pegbot.planning.planner import VerifiedPlan, VerifiedPlanner
from pegbot.robot_io.station import Station
from pegbot.runlog import RunLog


@dataclass
class MissionResult:
    """How the mission ended: success or the reason, its phases (name, t_start, t_end, s),
    the hole it measured in B (m), the plan, its last sighting and the failure's figures."""

    success: bool
    reason: str | None
    phases: list[dict]
    hole_B: np.ndarray | None = None
    axis_B: np.ndarray | None = None
    plan: VerifiedPlan | None = None
    sighting: Sighting | None = None
    extra: dict = field(default_factory=dict)


class Mission:
    """One run of the mission on a station: its phases built from `config`'s, run in turn
    on one MissionContext (see there for `on_insert_depth` and `observer`)."""

    def __init__(
        self,
        station: Station,
        params: RobotParams,
        log: RunLog | None = None,
        config: MissionConfig | None = None,
        planner: VerifiedPlanner | None = None,
        on_insert_depth=None,
        observer=None,
    ):
        self.ctx = MissionContext.build(
            station, params, log, config, planner, on_insert_depth=on_insert_depth, observer=observer
        )
        c = self.ctx.config
        reacquire = Reacquire(c.reacquire)
        self.search = Search(c.search)
        self.align, self.measure = Align(c.align, reacquire), Measure(c.measure, reacquire)
        self.plan = Plan(c.plan)
        self.insert = VisualInsert(c.visual, c.reacquire) if c.approach == "visual" else OpenLoopInsert()

    @property
    def phases(self) -> list[dict]:
        """The phases so far: name, t_start, t_end (s)."""
        return self.ctx.phases

    def _realigned(self, state: MissionState, attempt: int) -> bool:
        """True when the measured hole is abreast of the yaw axis, or the realigns are spent;
        else the next alignment starts from the last sighting."""
        c = self.ctx.config
        off = math.hypot(state.hole.offset_m, state.hole.sideways_m)
        if off < 2 * self.ctx.params.base_control.dead_band_m or attempt == c.max_realigns:
            return True
        state.sighting = self.ctx.last_sighting
        return False

    def run(self) -> MissionResult:
        """Run to the end; never raises for a mission failure (the result says why)."""
        ctx, state = self.ctx, MissionState()
        ctx.log.write("mission_start", t=ctx.station.time())
        try:
            self.search.run(ctx, state)
            for attempt in range(ctx.config.max_realigns + 1):
                self.align.run(ctx, state)
                self.measure.run(ctx, state)
                if self._realigned(state, attempt):
                    break
            self.plan.run(ctx, state)
            self.insert.run(ctx, state)
            ctx.end(ctx.phase("done"))
            ctx.station.halt()
            ctx.log.write("mission_end", success=True, t=ctx.station.time())
            return self._result(state, True)
        except MissionFailed as e:
            ctx.station.halt()
            ctx.end(ctx.phase("failed", reason=e.reason))
            ctx.log.write("mission_end", success=False, reason=e.reason, t=ctx.station.time(), **e.fields)
            return self._result(state, False, e)

    def _result(
        self, state: MissionState, success: bool, error: MissionFailed | None = None
    ) -> MissionResult:
        hole = state.hole
        return MissionResult(
            success,
            None if error is None else error.reason,
            self.ctx.phases,
            None if hole is None else hole.p_B,
            None if hole is None else hole.n_B,
            state.plan,
            self.ctx.last_sighting,
            {} if error is None else error.fields,
        )
