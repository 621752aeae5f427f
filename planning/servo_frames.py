"""What the servos will really do: a plan sampled at the servo frame rate, turned into
whole PCA9685 counts by the servo codec (pegbot.models.servo_codec), and the tool error
that this quantisation causes. Times in s, angles in rad, tool errors in m; counts only in
the returned frames, at the servo boundary.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from pegbot.models import RobotParams
from pegbot.models.servo_codec import ServoCodec
from pegbot.planning.insertion import Plan
from pegbot.planning.kinematics import ArmKinematics

_CORNERS = np.array(list(itertools.product((0, 1), repeat=4)))  # floor/ceil per joint


@dataclass(frozen=True)
class ServoFrames:
    """A plan as the servos get it: one row per 50 Hz frame."""

    t: np.ndarray  # (N,) s
    q_planned: np.ndarray  # (N, 4) rad
    counts: np.ndarray  # (N, 4) PCA9685 counts sent, joint order
    q_commanded: np.ndarray  # (N, 4) rad the counts stand for
    tool_error_m: np.ndarray  # (N,) |p_T(q_commanded - sag) - p_T(q_planned)|
    on_line: np.ndarray  # (N,) bool: frame inside an insert/retract phase
    needed_counts: np.ndarray  # (N, 4) fractional counts of the plan plus its sag lead, unclamped

    @property
    def insertion_error_m(self) -> float:
        """Largest tool error (m) over the frames of the straight insertion and retraction."""
        return float(self.tool_error_m[self.on_line].max()) if self.on_line.any() else 0.0


class ServoQuantizer:
    """Joint angles -> PCA9685 counts through the servo codec, choosing per frame the rounding
    (floor or ceil per joint) that puts the tool nearest its planned point.

    With `dynamics`, each command also leads the plan by the servo's predicted sag: a
    hobby servo's position loop is a stiff spring (robot.toml servo.stiffness_nm_per_rad),
    so holding torque tau costs tau / stiffness of angle; the command adds it back."""

    def __init__(self, params: RobotParams, dynamics=None):
        self.params = params
        self.kin = ArmKinematics.from_params(params)
        self.codec = ServoCodec.from_params(params)
        self.dynamics = dynamics

    def counts_to_q(self, counts: np.ndarray) -> np.ndarray:
        """(N, 4) PCA9685 counts -> (N, 4) joint angles (rad)."""
        return self.codec.decode(np.atleast_2d(counts))

    def sag(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Predicted lag of each servo (rad) behind its command: tau / stiffness."""
        if self.dynamics is None:
            return np.zeros_like(np.atleast_2d(q))
        tau = self.dynamics.inverse_dynamics_along(q, qd, qdd)
        return tau / self.params.servo.stiffness_nm_per_rad

    def quantize(
        self, q: np.ndarray, best_rounding: bool = True, sag: np.ndarray | None = None
    ) -> np.ndarray:
        """Counts (N, 4) for joint angles (N, 4) rad (plus the predicted `sag`): nearest count
        per joint, or, with `best_rounding`, the floor/ceil combination that puts the tool,
        once the servos sag, nearest its planned point."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        sag = np.zeros_like(q) if sag is None else np.atleast_2d(sag)
        exact = self.codec.exact_counts(q + sag)
        if not best_rounding:
            return self.codec.clip_counts(np.rint(exact))
        cand = self.codec.clip_counts(np.floor(exact)[:, None, :] + _CORNERS[None, :, :])  # (N, 16, 4)
        n = q.shape[0]
        q_c = self.counts_to_q(cand.reshape(-1, 4)).reshape(n, 16, 4) - sag[:, None, :]
        err = np.linalg.norm(self.kin.tool_point(q_c) - self.kin.tool_point(q)[:, None, :], axis=-1)
        return cand[np.arange(n), np.argmin(err, axis=1)]

    def frames(self, plan: Plan, best_rounding: bool = True) -> ServoFrames:
        rate = self.codec.pca.frame_hz
        n = int(np.floor(plan.duration * rate)) + 1
        t = np.arange(n) / rate
        if t[-1] < plan.duration:
            t = np.append(t, plan.duration)
        q = plan.evaluate(t)
        sag = self.sag(q, plan.evaluate(t, 1), plan.evaluate(t, 2))
        counts = self.quantize(q, best_rounding, sag)
        q_c = self.counts_to_q(counts)
        err = np.linalg.norm(self.kin.tool_point(q_c - sag) - self.kin.tool_point(q), axis=1)
        idx = plan.phase_index(t)
        on_line = np.array([plan.phases[i].line is not None for i in idx])
        needed = self.codec.exact_counts(q + sag, clip_pulse=False)
        return ServoFrames(t, q, counts, q_c, err, on_line, needed)
