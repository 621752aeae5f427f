"""The mission: search -> align -> measure -> plan -> insert -> retract -> done, or failed
with a reason. It runs unchanged on the simulated or the hardware station, through the
station interface (`pegbot.robot_io.station.Station`). Times in s (the station's clock), lengths in m, angles
in rad. Every phase has a timeout; every phase's start, end and key numbers go to the run
log as they happen.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from pegbot.mission.approach import PEG_FRAMES, ApproachState, VisualApproach
from pegbot.models import RobotParams
from pegbot.perception.geometry import estimate_hole, to_base
from pegbot.perception.peg import peg_ignore_mask
from pegbot.perception.target import Detection, TargetDetector
from pegbot.planning.base_control import BaseController, along_path_offset
from pegbot.planning.exceptions import PlanningError
from pegbot.planning.insertion import HoleTarget
from pegbot.planning.kinematics import ArmKinematics
from pegbot.planning.planner import VerifiedPlan, VerifiedPlanner
from pegbot.planning.visual_servo import learned_insertion_line, seen_hole_B
from pegbot.robot_io.station import Frame, Station
from pegbot.runlog import RunLog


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
    # wrist pitch offsets scanned while searching, one per control period: level, down for
    # low holes, up for high ones (beyond +0.3 the forearm's wrist servo enters the view)
    search_tilts_rad: tuple[float, ...] = (0.0, -0.2, 0.3)
    approach: str = "servo"  # "servo": close the loop on the camera from the standoff; "open-loop"
    servo_mode: str = "pbvs"  # or "ibvs"
    servo_timeout_s: float = 8.0
    servo_lost_frames: int = 5  # consecutive frames without the target: back off and report
    servo_settled_frames: int = 3
    servo_stall_frames: int = 8  # no better frame for this long: settle on the best one seen
    servo_final_standoff_m: float = 0.004  # the servo closes in to here; the rest is open-loop
    servo_closing_speed_m_s: float = 0.05
    servo_closing_score: float = 3.0  # start closing in once within this many times every tolerance
    servo_resolution_factor: float = 1.3  # settle on the best frame if it is this near the tolerances
    back_off_m: float = 0.03
    # the car's tracks take the sideways miss the yaw's counts leave (one count moves the
    # tip some 2 mm): once closing in, the yaw holds and the car is nudged, a frame at a time
    servo_base_nudge: bool = True
    servo_nudge_tol_m: float = 0.0003  # sideways miss at the insertion's depth left to the car
    servo_nudge_settle_frames: int = 4  # frames after a nudge before the next (the car coasts)
    servo_max_nudges: int = 12


@dataclass
class Sighting:
    """The hole seen in one frame, in B (m) and in C, with the detection."""

    p_B: np.ndarray
    n_B: np.ndarray
    offset_m: float
    detection: Detection
    frame: object
    q: np.ndarray | None = None  # the arm's angles (rad) it was carried into B with


@dataclass
class HoleEstimate:
    """The hole as the measure phase settled on it: mouth p_B (m) and axis n_B (unit) in B,
    and its offset along the car's path (m)."""

    p_B: np.ndarray
    n_B: np.ndarray
    offset_m: float


@dataclass
class MissionResult:
    success: bool
    reason: str | None
    phases: list[dict]
    hole_B: np.ndarray | None = None
    axis_B: np.ndarray | None = None
    plan: VerifiedPlan | None = None
    sighting: Sighting | None = None
    extra: dict = field(default_factory=dict)


def sight_frame(frame, servo_echo, detector, params, kin, config) -> tuple[Detection, Sighting | None]:
    """The target detected in `frame` and, when it is found with confidence and its depth
    gives the hole, the hole carried into B through the arm's angles `servo_echo()` (rad,
    read after the detection, as the mission does). The mission's and the replay's sighting."""
    ignore = peg_ignore_mask(frame.color)  # the arm's own peg may stand in front of the board
    det = detector.detect(frame.color, ignore)
    if not det.found or det.target.confidence < config.min_confidence or frame.depth_m is None:
        return det, None
    hole = estimate_hole(det.target, frame.depth_m, params.camera.intrinsics, ignore)
    if hole is None:
        return det, None
    q = servo_echo()
    p_B, n_B = to_base(hole.p_C, hole.n_C, kin.fk(q), params.camera.X_EC)
    try:
        offset = along_path_offset(p_B, n_B)
    except ValueError:
        return det, None
    return det, Sighting(p_B, n_B, offset, det, frame, q)


def hole_from_sightings(p_B, n_B) -> tuple[HoleEstimate, float]:
    """The measure phase's estimate from its sightings' mouths p_B (m) and axes n_B in B:
    the median mouth, the mean axis; and the sightings' spread about it (m)."""
    p = np.median(np.array(p_B), axis=0)
    n = np.mean(np.array(n_B), axis=0)
    n /= np.linalg.norm(n)
    spread = float(np.max(np.linalg.norm(np.array(p_B) - p, axis=1)))
    return HoleEstimate(p, n, along_path_offset(p, n)), spread


class MissionFailed(Exception):
    def __init__(self, reason: str, **fields):
        self.reason = reason
        self.fields = fields
        super().__init__(reason)


class Mission:
    """One run of the mission on a station."""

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
        # told of every frame looked at (a recorder, a viewer): observer.sighting(frame,
        # detection, sighting or None, phase name, its index in `phases`) for the search,
        # align and measure phases' frames, observer.servo_sighting(frame, detection, hole in
        # C or None, phase index) for the visual servo's
        self.observer = observer
        self.last_sighting: Sighting | None = None
        self.frame_s = 1.0 / params.camera.frame_rate_hz  # one camera frame (s)

    # ----------------------------------------------------------------- helpers
    def _phase(self, name: str, **fields) -> dict:
        ph = {"name": name, "t_start": self.station.time(), "t_end": None}
        self.phases.append(ph)
        self.log.write("phase_start", phase=name, t=ph["t_start"], **fields)
        return ph

    def _end(self, ph: dict, **fields) -> None:
        ph["t_end"] = self.station.time()
        self.log.write("phase_end", phase=ph["name"], t=ph["t_end"], **fields)

    def sight(self) -> Sighting | None:
        """Detect the target in the current frame and carry the hole into B."""
        frame = self.station.read_frame()
        det, m = sight_frame(
            frame, self.station.servo_echo, self.detector, self.params, self.kin, self.config
        )
        if m is not None:
            self.last_sighting = m
        elif not det.found or det.target.confidence < self.config.min_confidence or frame.depth_m is None:
            self.last_sighting = Sighting(np.full(3, np.nan), np.full(3, np.nan), math.nan, det, frame)
        if self.observer is not None:
            phase = self.phases[-1]["name"] if self.phases else None
            self.observer.sighting(frame, det, m, phase, len(self.phases) - 1)
        return m

    def aim(self, m: Sighting) -> None:
        """Point the camera at the hole: the arm's yaw through it (the board is then seen
        from along its axis as the car closes in, so its rings stay round) and the wrist's
        pitch to bring it to the image's centre row (clear of the tool in the lower part),
        within the search's tilts (beyond them the forearm enters the view)."""
        q = self.params.home_q.copy()
        lo, hi = self.params.limits.lower.copy(), self.params.limits.upper.copy()
        tilts = self.config.search_tilts_rad
        lo[3] = max(lo[3], q[3] + min(tilts) - 0.05)
        hi[3] = min(hi[3], q[3] + max(tilts) + 0.05)
        q[0] = float(np.clip(math.atan2(m.p_B[1], m.p_B[0]), lo[0], hi[0]))
        for _ in range(2):
            X_BC = self.kin.fk(q) @ self.params.camera.X_EC
            p_C = np.linalg.solve(X_BC, np.append(m.p_B, 1.0))[:3]
            q[3] += math.atan2(-p_C[1], p_C[2])
            q[3] = float(np.clip(q[3], lo[3] + 0.05, hi[3] - 0.05))
        self.station.command_servos(q)

    # ------------------------------------------------------------------ phases
    def _search(self) -> Sighting:
        ph = self._phase("search", speed_m_s=self.params.base_control.search_speed_m_s)
        c = self.config
        t0 = self.station.time()
        step = 0
        tilts = c.search_tilts_rad
        speed = self.params.servo.no_load_speed()
        while self.station.time() - t0 < c.search_timeout_s:
            # a frame is measured with the angles the arm was told a wait ago, which it has
            # reached by then: never with the tilt just commanded, which it has not
            m = self.sight()
            if m is not None:
                self.aim(m)
                self._end(ph, found=True, p_B=m.p_B, offset_m=m.offset_m)
                return m
            # scan: the search pose, then tilted up, so that every hole height is whole in view
            q = self.params.home_q.copy()
            step += 1
            q[3] += tilts[step % len(tilts)]
            move_s = abs(tilts[step % len(tilts)] - tilts[(step - 1) % len(tilts)]) / speed
            self.station.command_servos(q)
            cmd = self.controller.command(None, self.station.time())
            self.station.command_base(cmd.v)
            self.station.wait(max(c.control_period_s, move_s + 2 * self.frame_s))
        self.station.halt()
        self._end(ph, found=False)
        raise MissionFailed("target not found", searched_s=c.search_timeout_s)

    def _align(self, first: Sighting) -> None:
        ph = self._phase("align", offset_m=first.offset_m)
        c = self.config
        t0 = self.station.time()
        still_since = None
        m = first
        while self.station.time() - t0 < c.align_timeout_s:
            cmd = self.controller.command(None if m is None else m.offset_m, self.station.time())
            self.station.command_base(cmd.v)
            if cmd.mode == "lost":
                self.station.halt()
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
            m = self.sight()
            if m is not None:
                self.aim(m)
        self.station.halt()
        self._end(ph, aligned=False)
        raise MissionFailed("alignment timed out", timeout_s=c.align_timeout_s)

    def _measure_hole(self) -> HoleEstimate:
        ph = self._phase("measure", frames=self.config.measure_frames)
        c = self.config
        self.station.command_base(0.0)
        t0 = self.station.time()
        ms: list[Sighting] = []
        while len(ms) < c.measure_frames and self.station.time() - t0 < c.measure_timeout_s:
            self.station.wait(self.frame_s)
            self.station.command_base(0.0)
            m = self.sight()
            if m is not None:
                ms.append(m)
        if len(ms) < c.measure_frames:
            self._end(ph, frames=len(ms))
            raise MissionFailed("target lost", frames=len(ms))
        hole, spread = hole_from_sightings([m.p_B for m in ms], [m.n_B for m in ms])
        self._end(ph, p_B=hole.p_B, n_B=hole.n_B, offset_m=hole.offset_m, spread_m=spread)
        return hole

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

    def _play(
        self, vp: VerifiedPlan, t_from: float = 0.0, t_to: float = float("inf"), split_at: float | None = None
    ):
        """Send the plan's servo frames with t in [t_from, t_to] at 50 Hz. When `split_at` is
        given, the "insert" phase ends and "retract" starts there; the evaluation hook runs
        at the middle of the dwell."""
        frames, plan = vp.frames, vp.plan
        dwell = next((p for p in plan.phases if p.name == "dwell"), None)
        t_mid = None if dwell is None else dwell.t_start + 0.5 * dwell.traj.duration
        evaluated = False
        t_base = self.station.time()
        ph = self.phases[-1]
        sel = [i for i, t in enumerate(frames.t) if t_from - 1e-9 <= t <= t_to + 1e-9]
        for k, i in enumerate(sel):
            t = frames.t[i]
            if split_at is not None and ph["name"] == "insert" and t >= split_at:
                self._end(ph)
                ph = self._phase("retract")
            self.station.command_counts(frames.counts[i])  # exactly the verified frame
            self.station.command_base(0.0)
            dt = (frames.t[sel[k + 1]] - t) if k + 1 < len(sel) else 0.3
            self.station.wait(dt)
            if t_mid is not None and not evaluated and t + dt >= t_mid:
                evaluated = True
                if self.on_insert_depth is not None:
                    self.on_insert_depth(vp)
            if self.station.time() - t_base > plan.duration + 5.0:
                raise MissionFailed("execution timed out")
        return ph

    def _execute(self, vp: VerifiedPlan) -> None:
        plan = vp.plan
        dwell = next(p for p in plan.phases if p.name == "dwell")
        ph = self._phase("insert", plan_duration_s=plan.duration, approach="open-loop")
        ph = self._play(vp, split_at=dwell.t_end)
        self._end(ph)

    def _back_off(self, q: np.ndarray) -> None:
        """Withdraw along the tool's axis (model), then go home: never insert blind."""
        p = self.kin.tool_point(q) - self.config.back_off_m * self.kin.tool_direction(q)
        try:
            q_back = self.kin.ik(p, float(self.kin.pitch(q)), q).q
            self.station.command_servos(q_back)
            self.station.wait(0.5)
        except PlanningError:
            pass
        self.station.command_servos(self.params.home_q)
        self.station.wait(0.5)

    def _approach(self, vp: VerifiedPlan) -> ApproachState:
        """From the pre-insert pose, close the loop on the camera until the tool's axis
        points at the hole (`VisualApproach`, handed each frame): first hold the standoff,
        then close in along the hole's axis, still servoing, to a few millimetres from the
        mouth (only that last stretch is open-loop). Returns the approach's end state (what
        the servos hold, the axis samples)."""
        c = self.config
        ph = self._phase("servo", mode=c.servo_mode)
        frames = []
        for _ in range(PEG_FRAMES):
            self.station.wait(self.frame_s)
            frame = self.station.read_frame()
            frames.append(Frame(frame.color, frame.t, frame.depth_m))  # its depth read at its instant
        approach = VisualApproach(
            self.params, self.kin, self.planner.quantizer, c, self.detector, frames, vp.plan.depth_m
        )
        if self.observer is not None:
            index = len(self.phases) - 1
            approach.on_sight = lambda frame, det, hole: self.observer.servo_sighting(frame, det, hole, index)
        state = approach.start(self.station.command_echo(), vp.plan.standoff_m, self.frame_s)
        t0 = self.station.time()
        while self.station.time() - t0 < c.servo_timeout_s:
            out = approach.on_frame(self.station.read_frame(), self.station.time() - t0)
            if out.lost:
                self._end(ph, converged=False, lost=True)
                self._back_off(state.q)
                raise MissionFailed("target lost during the final approach", frames_lost=state.lost)
            if out.done:
                if state.at_resolution:
                    self.station.command_counts(state.best.counts)
                    self.station.wait(0.1)
                    state.q_held = state.best.held
                    state.servos = state.servos.after(state.best.counts)
                step = state.step
                self._end(
                    ph,
                    converged=True,
                    at_resolution=state.at_resolution,
                    position_error_m=step.position_error_m,
                    angle_error_rad=step.angle_error_rad,
                    image_error_px=step.image_error_px,
                    camera_offset_m=approach.camera_offset_m,
                    closing_from_s=state.t_closing,
                    servo_s=self.station.time() - t0,
                    sideways_miss_m=state.miss_m,
                    nudges=state.nudges,
                    travel_gain=state.travel_gain,
                )
                return state
            if out.counts is not None:
                self.station.command_counts(out.counts)
                self.station.command_base(0.0 if out.nudge is None else out.nudge.speed_m_s)
            self.station.wait(state.dt)
            if out.nudge is not None:
                self.station.command_base(0.0)
        step = state.step
        self._end(
            ph,
            converged=False,
            position_error_m=None if step is None else step.position_error_m,
            angle_error_rad=None if step is None else step.angle_error_rad,
        )
        self._back_off(state.q)
        raise MissionFailed("visual servo did not converge", timeout_s=c.servo_timeout_s)

    def _execute_approach(self, vp: VerifiedPlan) -> None:
        plan = vp.plan
        ph = self._phase("approach", plan_duration_s=plan.phases[0].t_end)
        self._play(vp, t_to=plan.phases[0].t_end)  # open-loop, to the standoff
        self._end(ph)
        approach = self._approach(vp)
        q, samples = approach.q_held, approach.samples
        miss = approach.miss_m if math.isfinite(approach.miss_m) else 0.0
        learned = learned_insertion_line(
            self.kin, samples, q, plan.depth_m, car_m=approach.car_m, miss_m=miss
        )
        self.log.write(
            "insertion_line",
            learned=learned is not None,
            samples=len(samples),
            rms_m=None if learned is None else learned.rms_m,
            length_m=None if learned is None else learned.length_m,
            turn_rad=None
            if learned is None
            else float(np.arccos(np.clip(learned.direction_B @ self.kin.tool_direction(q), -1, 1))),
        )
        try:  # the line's peg is checked against the hole's axis as the servo saw it
            if learned is None:
                step = approach.step
                line = self.planner.plan_line_from(
                    q,
                    self.config.servo_final_standoff_m + plan.depth_m,
                    plan.depth_m,
                    self.params.home_q,
                    servos=approach.servos,
                    hole=HoleTarget(*seen_hole_B(self.kin, q, step.p_E, step.n_E)),
                )
            else:
                line = self.planner.plan_line_from(
                    q,
                    learned.length_m,
                    plan.depth_m,
                    self.params.home_q,
                    direction_B=learned.direction_B,
                    servos=approach.servos,
                    hole=HoleTarget(learned.mouth_B, learned.axis_B),
                )
        except PlanningError as e:
            self._back_off(q)
            raise MissionFailed(f"plan infeasible: {e}") from None
        check = line.execution
        ph = self._phase(
            "insert",
            plan_duration_s=line.plan.duration,
            approach="servo",
            peg_stray_m=check.peg_stray_m,
            path_stray_m=check.path_stray_m,
            margin_m=check.margin_m,
        )
        dwell = next(p for p in line.plan.phases if p.name == "dwell")
        ph = self._play(line, split_at=dwell.t_end)
        self._end(ph)

    def run(self) -> MissionResult:
        """Run to the end; never raises for a mission failure (the result says why)."""
        self.log.write("mission_start", t=self.station.time())
        hole_B = axis_B = vp = None
        try:
            m = self._search()
            for attempt in range(self.config.max_realigns + 1):
                self._align(m)
                hole = self._measure_hole()
                hole_B, axis_B = hole.p_B, hole.n_B
                if (
                    abs(hole.offset_m) < 2 * self.params.base_control.dead_band_m
                    or attempt == self.config.max_realigns
                ):
                    break
                m = self.last_sighting
            vp = self._plan(hole_B, axis_B)
            if self.config.approach == "servo":
                self._execute_approach(vp)
            else:
                self._execute(vp)
            ph = self._phase("done")
            self._end(ph)
            self.station.halt()
            self.log.write("mission_end", success=True, t=self.station.time())
            return MissionResult(True, None, self.phases, hole_B, axis_B, vp, self.last_sighting)
        except MissionFailed as e:
            self.station.halt()
            ph = self._phase("failed", reason=e.reason)
            self._end(ph)
            self.log.write("mission_end", success=False, reason=e.reason, t=self.station.time(), **e.fields)
            return MissionResult(
                False, e.reason, self.phases, hole_B, axis_B, vp, self.last_sighting, e.fields
            )
