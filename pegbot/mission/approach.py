"""The visual approach: the final approach from the standoff closed on the camera. It is
handed the frames (so it runs the same on any station, and in tests on frames alone) and
answers the servo command for each; the mission reads the frames and sends the commands.
Lengths in m, angles in rad, times in s."""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from pegbot.models import RobotParams
from pegbot.perception.geometry import estimate_hole
from pegbot.perception.peg import camera_offset_from_peg, observe_peg, peg_ignore_mask
from pegbot.perception.target import TargetDetector
from pegbot.planning.kinematics import ArmKinematics
from pegbot.planning.visual_servo import AxisSample, VisualServo, VisualServoStep

PEG_FRAMES = 3  # frames read for the peg before the approach, one camera frame apart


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

    config: object  # MissionConfig: its servo_* thresholds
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

    def lose_frame(self) -> bool:
        """One more frame without the hole; True once the target counts as lost."""
        self.lost += 1
        return self.lost >= self.config.servo_lost_frames

    def observe(self, step: VisualServoStep, score: float, command_for, t: float) -> bool:
        """Take one frame's step (its tolerance score, `command_for(q) -> ApproachCommand`,
        the time since the approach began, s); True when the approach is done: converged at
        the final standoff, or at the servos' resolution (then `best` is the command to hold)."""
        c = self.config
        self.lost, self.step = 0, step
        if self.closing:
            self.samples.append(AxisSample(self.q_held, step.p_E, step.n_E))
        if self.best is None or score < self.best.score:
            self.best, self.since_best = replace(command_for(self.q), score=score), 0
        else:
            self.since_best += 1
        self.settled = self.settled + 1 if step.converged else 0
        # at the servos' resolution the loop may hop between two counts: keep the better
        self.at_resolution = (
            self.since_best >= c.servo_stall_frames and self.best.score < c.servo_resolution_factor
        )
        if not self.closing and (score <= c.servo_closing_score or self.at_resolution):
            self.closing, self.settled, self.t_closing = True, 0, t
        if self.closing and self.standoff_m > c.servo_final_standoff_m:
            self.standoff_m = max(
                c.servo_final_standoff_m, self.standoff_m - c.servo_closing_speed_m_s * self.dt
            )
            self.best, self.since_best, self.at_resolution = None, 0, False
            return False
        return self.closing and (self.settled >= c.servo_settled_frames or self.at_resolution)


@dataclass(frozen=True)
class ApproachOutput:
    """What one frame asks for: the PCA9685 counts to send (None: send nothing, wait a
    frame), or the end: `done` (converged; see the state's `at_resolution` and `best`) or
    `lost` (the target out of view for too many frames)."""

    counts: np.ndarray | None = None
    done: bool = False
    lost: bool = False


def hole_in_frame(frame, detector, intrinsics):
    """The target detected in `frame`, the peg masked out, and the hole in the camera frame
    (None if unseen): the visual servo's sighting, and its replay's."""
    ignore = peg_ignore_mask(frame.color)  # the peg is in front of the board
    det = detector.detect(frame.color, ignore)
    if not det.found or frame.depth_m is None:
        return det, None
    return det, estimate_hole(det.target, frame.depth_m, intrinsics, ignore)


def camera_mount_from_peg(params: RobotParams, frames) -> tuple[np.ndarray, np.ndarray]:
    """X_EC corrected by where the peg appears (and how far its surface is) in `frames`,
    and that correction (m, in C): the camera's true place on the tool."""
    intr, tool = params.camera.intrinsics, params.tool
    offsets = []
    for frame in frames:
        view = observe_peg(frame.color, frame.depth_m, intr)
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
    peg in `peg_frames`, then PBVS or IBVS (`config.servo_mode`) through the arm's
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
            kin, self.X_EC, params.camera.intrinsics, params.velocity_limits(), config.servo_mode
        )
        self.state: ApproachState | None = None
        self.on_sight = None  # told of each frame's detection and hole (a recorder's)

    def start(self, q: np.ndarray, standoff_m: float, dt: float) -> ApproachState:
        """Begin at the servos' echo `q` (rad), servoing to `standoff_m` (m), one frame `dt` (s)."""
        self.state = ApproachState(self.config, q, q.copy(), standoff_m, dt)
        return self.state

    def see_hole(self, frame):
        """The hole in `frame` (camera frame), the peg masked out; None if unseen. Told to
        `on_sight(frame, detection, hole)` when set."""
        det, hole = hole_in_frame(frame, self.detector, self.params.camera.intrinsics)
        if self.on_sight is not None:
            self.on_sight(frame, det, hole)
        return hole

    def command_for(self, q: np.ndarray) -> ApproachCommand:
        """The command for q: the PCA9685 counts that put the tool nearest where q would,
        the servos' sag included (what the plan's frames do for a whole plan)."""
        z = np.zeros((1, 4))
        sag = self.quantizer.sag(q[None, :], z, z)
        counts = self.quantizer.quantize(q[None, :], True, sag)
        command = self.quantizer.counts_to_q(counts)[0]
        return ApproachCommand(counts[0], command - sag[0])

    def on_frame(self, frame, t: float) -> ApproachOutput:
        """One frame, `t` s after the approach began: the command to send, or the end."""
        state = self.state
        hole = self.see_hole(frame)
        if hole is None:
            return ApproachOutput(lost=state.lose_frame())
        step = self.law.step(state.q, hole.p_C, hole.n_C, state.standoff_m)
        if state.observe(step, step.tolerance_score(self.law.gains), self.command_for, t):
            return ApproachOutput(done=True)
        lo, hi = self.params.limits.lower, self.params.limits.upper
        state.q = np.clip(state.q + step.qd * state.dt, lo, hi)
        cmd = self.command_for(state.q)
        state.q_held = cmd.held
        return ApproachOutput(counts=cmd.counts)
