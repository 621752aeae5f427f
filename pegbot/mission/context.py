"""What the mission's phases share: the station and the robot, the run log and the phases
so far, the detector, the base controller, the planner, and the few acts more than one
phase does (sight the hole, aim the camera at it, back off, play a plan's frames).
Times in s on the station's clock, lengths in m, angles in rad."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from pegbot.exceptions import MissionFailed
from pegbot.mission.config import MissionConfig
from pegbot.mission.sighting import HoleEstimate, Sighting, board_as_seen, sight_frame
from pegbot.models import RobotParams
from pegbot.perception.target import TargetDetector
from pegbot.planning.base_control import BaseController
from pegbot.planning.exceptions import PlanningError
from pegbot.planning.kinematics import ArmKinematics
from pegbot.planning.planner import VerifiedPlan, VerifiedPlanner
from pegbot.planning.search_pose import RING_RADIUS_M
from pegbot.robot_io.station import Station, arm_angles
from pegbot.runlog import RunLog

# Where the robot's own bodies hide the target from an aim, the wrist is tried this much
# further each way (rad), this many times.
AIM_STEP_RAD = 0.05
AIM_STEPS = 6


@dataclass
class MissionState:
    """What the phases have found so far: the latest sighting, the measured hole, the plan."""

    sighting: Sighting | None = None
    hole: HoleEstimate | None = None
    plan: VerifiedPlan | None = None


@dataclass
class MissionContext:
    """The station, the robot and what the phases share (see the module). `observer` is
    told of every frame looked at (a recorder, a viewer): observer.sighting(frame,
    detection, sighting or None, phase name, its index in `phases`) for the search, align
    and measure phases' frames, observer.visual_sighting(frame, detection, hole in C or
    None, phase index) for the visual approach's. `on_insert_depth(plan)` is called at the
    deepest point (an evaluation's hook)."""

    station: Station
    params: RobotParams
    log: RunLog
    config: MissionConfig
    planner: VerifiedPlanner
    kin: ArmKinematics
    detector: TargetDetector = field(default_factory=TargetDetector)
    observer: object = None
    on_insert_depth: object = None
    phases: list[dict] = field(default_factory=list)
    last_sighting: Sighting | None = None
    last_good: Sighting | None = None  # the last frame the hole was seen in
    print_scales: list = field(default_factory=list)  # the rings' print scale, each sighting that fitted it
    _checker: object = None  # `_view_checker`'s

    @classmethod
    def build(cls, station, params, log=None, config=None, planner=None, **hooks) -> MissionContext:
        """A context on `station` for `params`' robot (a fresh log, config and planner where
        none is given)."""
        return cls(
            station,
            params,
            log or RunLog(),
            config or MissionConfig(),
            planner or VerifiedPlanner(params),
            ArmKinematics.from_params(params),
            **hooks,
        )

    def __post_init__(self):
        self.controller = BaseController(self.params.base_control)
        self.frame_s = 1.0 / self.params.camera.frame_rate_hz  # one camera frame (s)

    def phase(self, name: str, **fields) -> dict:
        """Start the phase `name`: logged with `fields`, appended to `phases`."""
        ph = {"name": name, "t_start": self.station.time(), "t_end": None}
        self.phases.append(ph)
        self.log.write("phase_start", phase=name, t=ph["t_start"], **fields)
        return ph

    def end(self, ph: dict, **fields) -> None:
        """End the phase `ph`, its results in `fields`."""
        ph["t_end"] = self.station.time()
        self.log.write("phase_end", phase=ph["name"], t=ph["t_end"], **fields)

    def sight(self) -> Sighting | None:
        """Detect the target in the current frame and carry the hole into B."""
        frame = self.station.read_frame()
        det, m = sight_frame(
            frame,
            self.arm_angles,
            self.detector,
            self.params,
            self.kin,
            self.config.min_confidence,
            self.board(),
        )
        if m is not None:
            self.last_sighting = self.last_good = m
            if m.print_scale is not None:
                self.print_scales.append(m.print_scale)
        elif not det.found or det.target.confidence < self.config.min_confidence:
            self.last_sighting = Sighting(np.full(3, np.nan), np.full(3, np.nan), math.nan, det, frame)
        if self.observer is not None:
            phase = self.phases[-1]["name"] if self.phases else None
            self.observer.sighting(frame, det, m, phase, len(self.phases) - 1)
        return m

    def board(self):
        """The board as the planner has it (its file's rings), for the hole seen in one image."""
        return getattr(self.planner, "board", None)

    def seen_board(self):
        """The board with its rings as the sightings so far found them printed (the median of
        their fitted scales: `hole_seen`), where the rim that fixes the scale is hidden (the
        peg in front of it, close in); the planner's board (default: the packaged one) where
        none fitted one."""
        return board_as_seen(self.board(), self.print_scales)

    def arm_angles(self) -> np.ndarray:
        """The arm's angles (rad) a sighting is carried into B with (`station.arm_angles`)."""
        return arm_angles(self.station)

    def aim(self, m: Sighting) -> np.ndarray:
        """Point the camera at the hole: the arm's yaw through it (the board is then seen
        from along its axis as the car closes in, so its rings stay round) and the wrist's
        pitch to bring it to the image's centre row (clear of the tool in the lower part),
        within the search's tilts (beyond them the forearm enters the view). Returns the
        angles commanded (rad)."""
        q = self.params.home_q.copy()
        lo, hi = self.params.limits.lower.copy(), self.params.limits.upper.copy()
        tilts = self.config.search.tilts_rad
        lo[3] = max(lo[3], q[3] + min(tilts) - 0.05)
        hi[3] = min(hi[3], q[3] + max(tilts) + 0.05)
        q[0] = float(np.clip(math.atan2(m.p_B[1], m.p_B[0]), lo[0], hi[0]))
        for _ in range(2):
            X_BC = self.kin.fk(q) @ self.params.camera.X_EC
            p_C = np.linalg.solve(X_BC, np.append(m.p_B, 1.0))[:3]
            q[3] += math.atan2(-p_C[1], p_C[2])
            q[3] = float(np.clip(q[3], lo[3] + 0.05, hi[3] - 0.05))
        q = self.clear_view(q, m.p_B, lo[3] + 0.05, hi[3] - 0.05)
        self.station.command_servos(q)
        return q

    def clear_view(self, q: np.ndarray, p_B: np.ndarray, lo: float, hi: float) -> np.ndarray:
        """`q` (rad), or where the robot's own bodies would stand between the camera and the
        target's rings about p_B (m, in B; the plant's collision geometry,
        `CollisionChecker.view_blockers`), the nearest wrist pitch within [lo, hi] (rad, in
        AIM_STEP_RAD steps) whose view is clear and still holds the rings; `q` when none
        is (logged either way)."""
        checker = self._view_checker()
        X_EC = self.params.camera.X_EC
        blockers = checker.view_blockers(q, X_EC, p_B, RING_RADIUS_M)
        if not blockers:
            return q
        for k in range(1, AIM_STEPS + 1):
            for sign in (-1.0, 1.0):
                alt = q.copy()
                alt[3] = q[3] + sign * k * AIM_STEP_RAD
                if not lo <= alt[3] <= hi or not self._rings_in_view(alt, p_B):
                    continue
                if not checker.view_blockers(alt, X_EC, p_B, RING_RADIUS_M):
                    self.log.write(
                        "aim_cleared",
                        t=self.station.time(),
                        blockers=blockers,
                        wrist_change_rad=float(alt[3] - q[3]),
                    )
                    return alt
        self.log.write("aim_blocked", t=self.station.time(), blockers=blockers)
        return q

    def _view_checker(self):
        """The robot's collision geometry for `clear_view`: the planner's verifier's, else
        one of its own (made once)."""
        if self._checker is None:
            verifier = getattr(self.planner, "verifier", None)
            if verifier is not None:
                self._checker = verifier.collisions
            else:
                from pegbot.models.board import load_board
                from pegbot.planning.collisions import CollisionChecker

                self._checker = CollisionChecker(self.params, load_board())
        return self._checker

    def _rings_in_view(self, q: np.ndarray, p_B: np.ndarray) -> bool:
        """Whether the target's rings about p_B (m, in B) lie whole in the image at q (rad)."""
        intr = self.params.camera.intrinsics
        X_BC = self.kin.fk(q) @ self.params.camera.X_EC
        p_C = np.linalg.solve(X_BC, np.append(p_B, 1.0))[:3]
        if p_C[2] <= 0:
            return False
        u, v = intr.project(p_C)
        r = RING_RADIUS_M * intr.fx / p_C[2]
        w, h = intr.size
        return r <= u <= w - r and r <= v <= h - r

    def withdraw(self, q: np.ndarray) -> None:
        """Withdraw `back_off_m` along the tool's axis (model) from `q` (rad); nowhere when
        that point is out of reach."""
        p = self.kin.tool_point(q) - self.config.back_off_m * self.kin.tool_direction(q)
        try:
            q_back = self.kin.ik(p, float(self.kin.pitch(q)), q).q
            self.station.command_servos(q_back)
            self.station.wait(0.5)
        except PlanningError:
            pass

    def back_off(self, q: np.ndarray) -> None:
        """Withdraw along the tool's axis (model), then go home: never insert blind."""
        self.withdraw(q)
        self.station.command_servos(self.params.home_q)
        self.station.wait(0.5)

    def play(
        self, vp: VerifiedPlan, t_from: float = 0.0, t_to: float = float("inf"), split_at: float | None = None
    ) -> dict:
        """Send the plan's servo frames with t in [t_from, t_to] at their rate. When
        `split_at` is given, the "insert" phase ends and "retract" starts there; the
        evaluation hook runs at the middle of the dwell. Returns the phase under way."""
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
                self.end(ph)
                ph = self.phase("retract")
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
