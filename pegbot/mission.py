"""The mission: search -> align -> measure -> plan -> insert -> retract -> done, or failed
with a reason. It runs unchanged on the simulated or the hardware station, through the
small `MissionStation` interface. Times in s (the station's clock), lengths in m, angles
in rad. Every phase has a timeout; every phase's start, end and key numbers go to the run
log as they happen.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from models import RobotParams
from pegbot.runlog import RunLog
from perception.geometry import estimate_hole, to_base
from perception.target import Detection, TargetDetector
from planning.base_control import BaseController, along_path_offset
from planning.exceptions import PlanningError
from planning.kinematics import ArmKinematics
from planning.verified import VerifiedPlan, VerifiedPlanner


class MissionStation(Protocol):
    """What the mission needs from a station (simulated or real)."""

    def time(self) -> float: ...

    def wait(self, dt: float) -> None: ...

    def read_frame(self): ...  # .color (H, W, 3) BGR, .depth_m (H, W) m, .t s

    def command_servos(self, q: np.ndarray) -> None: ...

    def command_base(self, v: float) -> None: ...

    def servo_echo(self) -> np.ndarray: ...

    def stop(self) -> None: ...


@dataclass(frozen=True)
class MissionConfig:
    """Timeouts (s), rates, and acceptance thresholds of the mission."""

    search_timeout_s: float = 25.0
    align_timeout_s: float = 20.0
    measure_timeout_s: float = 5.0
    plan_timeout_s: float = 30.0  # wall-clock
    control_period_s: float = 0.1  # perception and base control while searching/aligning
    settle_s: float = 0.5  # still time before measuring
    measure_frames: int = 5
    min_confidence: float = 0.5
    axis_miss_tol_m: float = 0.006
    max_realigns: int = 2
    search_tilts_rad: tuple[float, ...] = (0.0, 0.3)  # wrist pitch offsets scanned while searching


@dataclass
class Measurement:
    """The hole seen in one frame, in B (m) and in C, with the detection."""

    p_B: np.ndarray
    n_B: np.ndarray
    offset_m: float
    detection: Detection
    frame: object


@dataclass
class MissionResult:
    success: bool
    reason: str | None
    phases: list[dict]
    hole_B: np.ndarray | None = None
    axis_B: np.ndarray | None = None
    plan: VerifiedPlan | None = None
    measurement: Measurement | None = None
    extra: dict = field(default_factory=dict)


class MissionFailed(Exception):
    def __init__(self, reason: str, **fields):
        self.reason = reason
        self.fields = fields
        super().__init__(reason)


class Mission:
    """One run of the mission on a station."""

    def __init__(
        self,
        station: MissionStation,
        params: RobotParams,
        log: RunLog | None = None,
        config: MissionConfig | None = None,
        planner: VerifiedPlanner | None = None,
        on_insert_depth=None,
    ):
        self.station = station
        self.params = params
        self.log = log or RunLog()
        self.config = config or MissionConfig()
        self.kin = ArmKinematics.from_params(params)
        self.detector = TargetDetector()
        self.controller = BaseController(params.base_control)
        self.planner = planner or VerifiedPlanner(params)
        self.phases: list[dict] = []
        self.on_insert_depth = on_insert_depth  # called at the deepest point (evaluation hook)
        self.last_measurement: Measurement | None = None

    # ----------------------------------------------------------------- helpers
    def _phase(self, name: str, **fields) -> dict:
        ph = {"name": name, "t_start": self.station.time(), "t_end": None}
        self.phases.append(ph)
        self.log.write("phase_start", phase=name, t=ph["t_start"], **fields)
        return ph

    def _end(self, ph: dict, **fields) -> None:
        ph["t_end"] = self.station.time()
        self.log.write("phase_end", phase=ph["name"], t=ph["t_end"], **fields)

    def measure(self) -> Measurement | None:
        """Detect the target in the current frame and carry the hole into B."""
        frame = self.station.read_frame()
        det = self.detector.detect(frame.color)
        if not det.found or det.target.confidence < self.config.min_confidence or frame.depth_m is None:
            self.last_measurement = Measurement(np.full(3, np.nan), np.full(3, np.nan), math.nan, det, frame)
            return None
        hole = estimate_hole(det.target, frame.depth_m, self.params.camera.intrinsics)
        if hole is None:
            return None
        q = self.station.servo_echo()
        p_B, n_B = to_base(hole.p_C, hole.n_C, self.kin.fk(q), self.params.camera.X_EC)
        try:
            offset = along_path_offset(p_B, n_B)
        except ValueError:
            return None
        m = Measurement(p_B, n_B, offset, det, frame)
        self.last_measurement = m
        return m

    def aim(self, m: Measurement) -> None:
        """Point the camera at the hole: the arm's yaw through it (the board is then seen
        from along its axis as the car closes in, so its rings stay round) and the wrist's
        pitch to bring it to the image's centre row (clear of the tool in the lower part)."""
        q = self.params.home_q.copy()
        lo, hi = self.params.limits.lower, self.params.limits.upper
        q[0] = float(np.clip(math.atan2(m.p_B[1], m.p_B[0]), lo[0], hi[0]))
        for _ in range(2):
            X_BC = self.kin.fk(q) @ self.params.camera.X_EC
            p_C = np.linalg.solve(X_BC, np.append(m.p_B, 1.0))[:3]
            q[3] += math.atan2(-p_C[1], p_C[2])
            q[3] = float(np.clip(q[3], lo[3] + 0.05, hi[3] - 0.05))
        self.station.command_servos(q)

    # ------------------------------------------------------------------ phases
    def _search(self) -> Measurement:
        ph = self._phase("search", speed_m_s=self.params.base_control.search_speed_m_s)
        c = self.config
        t0 = self.station.time()
        step = 0
        while self.station.time() - t0 < c.search_timeout_s:
            # scan: the search pose, then tilted up, so that every hole height is whole in view
            q = self.params.home_q.copy()
            q[3] += c.search_tilts_rad[(step // 2) % len(c.search_tilts_rad)]
            self.station.command_servos(q)
            step += 1
            m = self.measure()
            if m is not None:
                self.aim(m)
                self._end(ph, found=True, p_B=m.p_B, offset_m=m.offset_m)
                return m
            cmd = self.controller.command(None, self.station.time())
            self.station.command_base(cmd.v)
            self.station.wait(c.control_period_s)
        self.station.stop()
        self._end(ph, found=False)
        raise MissionFailed("target not found", searched_s=c.search_timeout_s)

    def _align(self, first: Measurement) -> None:
        ph = self._phase("align", offset_m=first.offset_m)
        c = self.config
        t0 = self.station.time()
        still_since = None
        m = first
        while self.station.time() - t0 < c.align_timeout_s:
            cmd = self.controller.command(None if m is None else m.offset_m, self.station.time())
            self.station.command_base(cmd.v)
            if cmd.mode == "lost":
                self.station.stop()
                self._end(ph, aligned=False)
                raise MissionFailed("target lost", lost_for_s=self.params.base_control.lost_timeout_s)
            if cmd.mode == "stopped" and m is not None:
                still_since = self.station.time() if still_since is None else still_since
                if self.station.time() - still_since >= c.settle_s:
                    self._end(ph, aligned=True, offset_m=m.offset_m)
                    return
            else:
                still_since = None
            self.station.wait(c.control_period_s)
            m = self.measure()
            if m is not None:
                self.aim(m)
        self.station.stop()
        self._end(ph, aligned=False)
        raise MissionFailed("alignment timed out", timeout_s=c.align_timeout_s)

    def _measure(self) -> tuple[np.ndarray, np.ndarray, float]:
        ph = self._phase("measure", frames=self.config.measure_frames)
        c = self.config
        self.station.command_base(0.0)
        t0 = self.station.time()
        ms: list[Measurement] = []
        while len(ms) < c.measure_frames and self.station.time() - t0 < c.measure_timeout_s:
            self.station.wait(1.0 / 30.0)
            self.station.command_base(0.0)
            m = self.measure()
            if m is not None:
                ms.append(m)
        if len(ms) < c.measure_frames:
            self._end(ph, frames=len(ms))
            raise MissionFailed("target lost", frames=len(ms))
        p = np.median(np.array([m.p_B for m in ms]), axis=0)
        n = np.mean(np.array([m.n_B for m in ms]), axis=0)
        n /= np.linalg.norm(n)
        offset = along_path_offset(p, n)
        spread = float(np.max(np.linalg.norm(np.array([m.p_B for m in ms]) - p, axis=1)))
        self._end(ph, p_B=p, n_B=n, offset_m=offset, spread_m=spread)
        return p, n, offset

    def _plan(self, p: np.ndarray, n: np.ndarray) -> VerifiedPlan:
        ph = self._phase("plan")
        t0 = time.perf_counter()
        try:
            vp = self.planner.plan(
                p, n, self.station.servo_echo(), axis_miss_tol_m=self.config.axis_miss_tol_m
            )
        except PlanningError as e:
            self._end(ph, feasible=False, error=str(e))
            details = e.to_json() if hasattr(e, "to_json") else {}
            raise MissionFailed(
                f"plan infeasible: {e}",
                constraint=details.get("constraint"),
                excess=details.get("excess"),
                plan_phase=details.get("phase"),
            ) from None
        wall = time.perf_counter() - t0
        self._end(ph, feasible=True, duration_s=vp.plan.duration, plan_wall_s=wall, branch=vp.plan.branch)
        return vp

    def _execute(self, vp: VerifiedPlan) -> None:
        frames = vp.frames
        plan = vp.plan
        dwell = next(p for p in plan.phases if p.name == "dwell")
        t_mid = dwell.t_start + 0.5 * dwell.traj.duration
        retract_start = dwell.t_end
        ph = self._phase("insert", plan_duration_s=plan.duration)
        evaluated = False
        t_base = self.station.time()
        for i, (t, q) in enumerate(zip(frames.t, frames.q_commanded, strict=True)):
            if ph["name"] == "insert" and t >= retract_start:
                self._end(ph)
                ph = self._phase("retract")
            self.station.command_servos(q)
            self.station.command_base(0.0)
            dt = (frames.t[i + 1] - t) if i + 1 < len(frames.t) else 0.3
            self.station.wait(dt)
            if not evaluated and t + dt >= t_mid:
                evaluated = True
                if self.on_insert_depth is not None:
                    self.on_insert_depth(vp)
            if self.station.time() - t_base > plan.duration + 5.0:
                raise MissionFailed("execution timed out")
        self._end(ph)

    def run(self) -> MissionResult:
        """Run to the end; never raises for a mission failure (the result says why)."""
        self.log.write("mission_start", t=self.station.time())
        hole_B = axis_B = vp = None
        try:
            m = self._search()
            for attempt in range(self.config.max_realigns + 1):
                self._align(m)
                hole_B, axis_B, offset = self._measure()
                if (
                    abs(offset) < 2 * self.params.base_control.dead_band_m
                    or attempt == self.config.max_realigns
                ):
                    break
                m = self.last_measurement
            vp = self._plan(hole_B, axis_B)
            self._execute(vp)
            ph = self._phase("done")
            self._end(ph)
            self.station.stop()
            self.log.write("mission_end", success=True, t=self.station.time())
            return MissionResult(True, None, self.phases, hole_B, axis_B, vp, self.last_measurement)
        except MissionFailed as e:
            self.station.stop()
            ph = self._phase("failed", reason=e.reason)
            self._end(ph)
            self.log.write("mission_end", success=False, reason=e.reason, t=self.station.time(), **e.fields)
            return MissionResult(
                False, e.reason, self.phases, hole_B, axis_B, vp, self.last_measurement, e.fields
            )
