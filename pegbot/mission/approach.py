"""The visual approach: the final approach from the standoff closed on the camera. It is
handed the frames (so it runs the same on any station, and in tests on frames alone) and
answers the servo command for each; the mission reads the frames and sends the commands.
Lengths in m, angles in rad, times in s."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from pegbot.mission.config import VisualApproachConfig
from pegbot.mission.sighting import hole_seen, peg_region_of
from pegbot.models import RobotParams
from pegbot.perception.peg import camera_offset_from_peg, observe_peg, peg_ignore_mask, predicted_peg_top
from pegbot.perception.target import TargetDetector
from pegbot.planning.base_control import Nudge, nudge_for, path_lag
from pegbot.planning.defaults import DEPTH_M
from pegbot.planning.kinematics import ArmKinematics
from pegbot.planning.servo_frames import ServoState
from pegbot.planning.visual_servo import AxisSample, VisualServo, VisualServoStep, sideways_miss_m

PEG_FRAMES = 3  # frames read for the peg before the approach, one camera frame apart
PEG_NEAR_MARGIN_M = (
    0.008  # what stands this much beyond the peg's far rim (m) is not the peg: the board is further
)
MIN_PATH_SHARE = 0.5  # the car nudges only where its travel moves the tool this much sideways


@dataclass(frozen=True)
class ApproachCommand:
    """The PCA9685 counts (joint order) that put the tool nearest where q would, the
    configuration the arm holds with them once the servos sag (rad), and the score of the
    frame it answered."""

    counts: np.ndarray
    held: np.ndarray
    score: float = math.inf


@dataclass
class ApproachState:
    """The approach from the standoff, frame by frame: the configuration the law integrates
    (`q`, rad) and the one the servos hold (`q_held`: the last command less its sag lead),
    the standoff it servos to (m, shrinking once closing in), the counters of lost,
    converged and no-better frames, the best command so far, and the axis samples taken
    while closing in."""

    config: VisualApproachConfig
    q: np.ndarray
    q_held: np.ndarray
    standoff_m: float
    dt: float  # one frame (s)
    lost: int = 0
    settled: int = 0
    since_best: int = 0
    best: ApproachCommand | None = None
    at_resolution: bool = False
    closing: bool = False
    t_closing: float | None = None
    step: VisualServoStep | None = None
    samples: list[AxisSample] = field(default_factory=list)
    # the car's part: once closing in the yaw holds its count and the tracks take the
    # sideways miss, a nudge at a time, each once the car has come to rest
    servos: ServoState | None = None  # where the servos stand: the counts last sent
    yaw_held: bool = False
    yaw_count: float | None = None  # the yaw's PCA9685 count, once held
    miss_m: float = math.nan  # the sideways miss at the insertion's depth, this frame (m)
    nudges: list[dict] = field(default_factory=list)  # each: speed, expected and seen travel (m)
    still: int = 0  # frames since the last nudge
    travel_gain: float = 1.0  # the car's travel over the motors' model's, as the nudges show it
    car_m: float = 0.0  # how far the nudges have rolled the car along +x_B (m, as best known)

    def base_ready(self) -> bool:
        """True when the car has nothing more to do: not nudging, or come to rest with the
        miss within tolerance (or out of nudges)."""
        c = self.config
        if not self.yaw_held:
            return not c.base_nudge
        return self.still >= c.nudge_settle_frames and (
            abs(self.miss_m) <= c.nudge_tol_m or len(self.nudges) >= c.max_nudges
        )

    def lose_frame(self) -> bool:
        """One more frame without the hole; True once the target counts as lost."""
        self.lost += 1
        return self.lost >= self.config.lost_frames

    def observe(self, step: VisualServoStep, score: float, command_for, t: float) -> bool:
        """Take one frame's step (its tolerance score, `command_for(q) -> ApproachCommand`,
        the time since the approach began, s); True when the approach is done: converged at
        the final standoff, or at the servos' resolution (then `best` is the command to hold)."""
        c = self.config
        self.lost, self.step = 0, step
        if self.closing:
            self.samples.append(AxisSample(self.q_held, step.p_E, step.n_E, self.car_m))
        if self.best is None or score < self.best.score:
            self.best, self.since_best = replace(command_for(self.q), score=score), 0
        else:
            self.since_best += 1
        self.settled = self.settled + 1 if step.converged and self.base_ready() else 0
        # at the servos' resolution the loop may hop between two counts: keep the better
        self.at_resolution = (
            self.since_best >= c.stall_frames and self.best.score < c.resolution_factor and self.base_ready()
        )
        if not self.closing and (score <= c.closing_score or self.at_resolution):
            self.closing, self.settled, self.t_closing = True, 0, t
        if self.closing and self.standoff_m > c.final_standoff_m:
            self.standoff_m = max(c.final_standoff_m, self.standoff_m - c.closing_speed_m_s * self.dt)
            self.best, self.since_best, self.at_resolution = None, 0, False
            return False
        return self.closing and (self.settled >= c.settled_frames or self.at_resolution)


@dataclass(frozen=True)
class ApproachOutput:
    """What one frame asks for: the PCA9685 counts to send (None: send nothing, wait a
    frame), or the end: `done` (converged; see the state's `at_resolution` and `best`) or
    `lost` (the target out of view for too many frames)."""

    counts: np.ndarray | None = None
    done: bool = False
    lost: bool = False
    nudge: Nudge | None = None  # drive the tracks this way for one frame, then stop


def hole_in_frame(frame, detector, params: RobotParams, board=None):
    """The target detected in `frame`, the peg masked out, and the hole in the camera frame
    (None if unseen; `hole_seen`): the visual servo's sighting, and its replay's."""
    ignore = peg_ignore_mask(frame.color, region=peg_region_of(params))  # the peg is in front of the board
    det = detector.detect(frame.color, ignore)
    if not det.found:
        return det, None
    return det, hole_seen(det.target, frame, params, ignore, board)


def camera_mount_from_peg(params: RobotParams, frames) -> tuple[np.ndarray, np.ndarray]:
    """X_EC corrected by where the peg appears (and how far its surface is) in `frames`,
    and that correction (m, in C): the camera's true place on the tool."""
    intr, tool = params.camera.intrinsics, params.tool
    # nearer than the peg's far rim (as the model has it) and a margin: the peg, whatever its colour
    near_m = predicted_peg_top(params.camera.X_EC, intr, tool.peg_radius_m, tool.p_ET)[1] + PEG_NEAR_MARGIN_M
    offsets = []
    for frame in frames:
        view = observe_peg(frame.color, frame.depth_m, intr, near_m=near_m, region=peg_region_of(params))
        if view is not None:
            offsets.append(
                camera_offset_from_peg(
                    view, params.camera.X_EC, intr, tool.peg_radius_m, tool.p_ET, tool.peg_length_m
                )
            )
    X_EC = params.camera.X_EC.copy()
    offset = np.median(offsets, axis=0) if offsets else np.zeros(3)
    X_EC[:3, 3] += X_EC[:3, :3] @ offset
    return X_EC, offset


class VisualApproach:
    """The final approach's control loop, frame by frame: the camera mount read off the
    peg in `peg_frames`, then PBVS or IBVS (`config.mode`) through the arm's
    Jacobian, within the joint limits, each command rounded to the PCA9685 counts that put
    the tool nearest its target, the servos' sag included (`quantizer`)."""

    def __init__(
        self,
        params: RobotParams,
        kin: ArmKinematics,
        quantizer,
        config,
        detector: TargetDetector,
        peg_frames,
        depth_m: float = DEPTH_M,
        board=None,
    ):
        self.params, self.kin, self.quantizer, self.config, self.detector = (
            params,
            kin,
            quantizer,
            config,
            detector,
        )
        self.X_EC, self.camera_offset_m = camera_mount_from_peg(params, peg_frames)
        self.law = VisualServo(
            kin, self.X_EC, params.camera.intrinsics, params.velocity_limits(), config.mode
        )
        self.depth_m = depth_m  # the insertion's depth (m): the car aims the axis right there
        self.board = board  # the rings as printed, for a camera without depth (None: the packaged board)
        self.state: ApproachState | None = None
        self.on_sight = None  # told of each frame's detection and hole (a recorder's)

    def start(self, echo, standoff_m: float, dt: float) -> ApproachState:
        """Begin at the actuators' echo `echo` (a CommandEcho: rad and counts), servoing to
        `standoff_m` (m), one frame `dt` (s)."""
        q = np.asarray(echo.q, dtype=float)
        self.state = ApproachState(self.config, q, q.copy(), standoff_m, dt)
        self.state.servos = ServoState.at(np.asarray(echo.raw, dtype=float))
        return self.state

    def see_hole(self, frame):
        """The hole in `frame` (camera frame), the peg masked out; None if unseen. Told to
        `on_sight(frame, detection, hole)` when set."""
        det, hole = hole_in_frame(frame, self.detector, self.params, self.board)
        if self.on_sight is not None:
            self.on_sight(frame, det, hole)
        return hole

    def command_for(
        self, q: np.ndarray, yaw_count: float | None = None, servos: ServoState | None = None
    ) -> ApproachCommand:
        """The command for q: the PCA9685 counts that put the peg nearest where q would,
        sent from `servos`, their sag and play included, the yaw at `yaw_count` when given
        (`hold_counts`); and where the joints then settle."""
        z = np.zeros((1, 4))
        sag = self.quantizer.sag(q[None, :], z, z)[0]
        counts = self.quantizer.hold_counts(q, sag, yaw_count, servos)
        tau = self.quantizer.holding_torque(q)[0]
        held, _ = self.quantizer.settled(counts, sag, tau, servos)
        return ApproachCommand(counts, held[0])

    def on_frame(self, frame, t: float) -> ApproachOutput:
        """One frame, `t` s after the approach began: the command to send, or the end."""
        state = self.state
        hole = self.see_hole(frame)
        if hole is None:
            return ApproachOutput(lost=state.lose_frame())
        step = self.law.step(state.q, hole.p_C, hole.n_C, state.standoff_m, hold_yaw=state.yaw_held)
        state.still += 1
        if state.yaw_held:
            state.miss_m = sideways_miss_m(state.q, self.kin, step.p_E, step.n_E, self.depth_m)
            self._saw_nudge(state)
        command_for = lambda q: self.command_for(q, state.yaw_count, state.servos)  # noqa: E731
        if state.observe(step, step.tolerance_score(self.law.gains), command_for, t):
            return ApproachOutput(done=True)
        if state.closing and self.config.base_nudge and not state.yaw_held:
            # from here the yaw holds its count; the car takes the miss
            state.yaw_held, state.yaw_count = True, float(command_for(state.q).counts[0])
        lo, hi = self.params.limits.lower, self.params.limits.upper
        state.q = np.clip(state.q + step.qd * state.dt, lo, hi)
        cmd = command_for(state.q)
        state.q_held = cmd.held
        state.servos = state.servos.after(cmd.counts)
        return ApproachOutput(counts=cmd.counts, nudge=self._nudge(state))

    def _nudge(self, state: ApproachState) -> Nudge | None:
        """The nudge that takes out this frame's sideways miss, when the car is at rest, the
        miss is beyond tolerance and nudges are left; None otherwise."""
        c = self.config
        if (
            not state.yaw_held
            or not math.isfinite(state.miss_m)
            or state.still < c.nudge_settle_frames
            or abs(state.miss_m) <= c.nudge_tol_m
            or len(state.nudges) >= c.max_nudges
        ):
            return None
        along = math.sin(float(state.q[0]))  # the miss one metre of the car's travel takes out
        if abs(along) < MIN_PATH_SHARE:
            return None
        distance = -state.miss_m / along / state.travel_gain
        nudge = nudge_for(distance, state.dt, path_lag(self.params), self.params.base_control)
        predicted = nudge.expected_m * state.travel_gain
        state.car_m += predicted
        state.nudges.append(
            {
                "speed_m_s": nudge.speed_m_s,
                "expected_m": nudge.expected_m,
                "predicted_m": predicted,
                "miss_before_m": state.miss_m,
            }
        )
        state.still = 0
        state.best, state.since_best, state.settled = None, 0, 0  # a new place for the car
        return nudge

    def _saw_nudge(self, state: ApproachState) -> None:
        """Once the car is at rest after a nudge, what it travelled (m, from the miss it
        took out), and the travel gain it shows (bounded, smoothed)."""
        if state.still != self.config.nudge_settle_frames or not state.nudges:
            return
        last = state.nudges[-1]
        seen = (last["miss_before_m"] - state.miss_m) / -math.sin(float(state.q[0]))
        last["seen_m"] = seen
        state.car_m += seen - last["predicted_m"]
        if abs(last["expected_m"]) >= self.config.nudge_tol_m:
            ratio = min(max(seen / last["expected_m"], 0.25), 4.0)
            state.travel_gain = math.sqrt(state.travel_gain * ratio)
