"""Independent verification of a plan: limits, torques (Drake), tool deviation, collisions.

It samples the plan densely and recomputes everything from the plan's q(t) alone: it
shares no state with the planner. Units: rad, rad/s, rad/s^2, N m, m.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pegbot.models import RobotParams
from pegbot.models.board import BoardSpec, load_board
from pegbot.planning.collisions import COLLISION_QUERY_M, CollisionChecker
from pegbot.planning.dynamics import ArmDynamics
from pegbot.planning.insertion import Plan
from pegbot.planning.kinematics import ArmKinematics
from pegbot.planning.servo_frames import ServoFrames, peg_stray_sq

VERIFY_RATE_HZ = 500.0
COLLISION_RATE_HZ = 100.0
LIMIT_TOL = 1e-9
INSERTION = ("insert", "dwell", "retract")  # the phases the body clearance is taken over


@dataclass(frozen=True)
class Failure:
    """One broken check: which constraint, where (phase, t s), by how much, and a message."""

    constraint: str
    phase: str
    t: float
    excess: float
    message: str

    def to_json(self) -> dict:
        return {
            "constraint": self.constraint,
            "phase": self.phase,
            "t": self.t,
            "excess": self.excess,
            "message": self.message,
        }


@dataclass
class VerificationReport:
    """Pass/fail of a plan, with every margin (positive = inside the limit)."""

    passed: bool
    failures: list[Failure]
    joint_limit_margin_rad: np.ndarray
    velocity_peak: np.ndarray
    acceleration_peak: np.ndarray
    torque_peak_nm: np.ndarray
    limits: dict
    peak_ratio: dict
    insertion_deviation_m: float
    axis_angle_error_rad: float
    min_clearance_m: float
    collision_pairs: list[str] = field(default_factory=list)
    starts_at_rest: bool = True
    ends_at_rest: bool = True

    def to_json(self) -> dict:
        return {
            "passed": self.passed,
            "failures": [f.to_json() for f in self.failures],
            "joint_limit_margin_rad": self.joint_limit_margin_rad.tolist(),
            "velocity_peak": self.velocity_peak.tolist(),
            "acceleration_peak": self.acceleration_peak.tolist(),
            "torque_peak_nm": self.torque_peak_nm.tolist(),
            "limits": {k: v.tolist() for k, v in self.limits.items()},
            "peak_ratio": self.peak_ratio,
            "insertion_deviation_m": self.insertion_deviation_m,
            "axis_angle_error_rad": self.axis_angle_error_rad,
            "min_clearance_m": self.min_clearance_m,
            "collision_pairs": self.collision_pairs,
        }


@dataclass(frozen=True)
class ExecutionCheck:
    """What the servos' frames leave of the plan's room, with the margin the executed
    motion needs beyond them (the step jolt, robot.toml servo.step_jolt_m):
    `peg_stray_m`, the largest distance across the insertion of the settled peg (tip or
    root) from the planned one; `clearance_m`, the smallest distance from an arm body other than the
    peg to the board from the mouth to full depth and back (None: no board modelled);
    and the failures. Lengths in m."""

    peg_stray_m: float
    clearance_m: float | None
    margin_m: float
    failures: list[Failure]
    path_stray_m: float | None = None  # the same of the foreseen path in the hole (frames.q_path)


class PlanVerifier:
    """Checks a plan against the robot's limits and the scene, independently of the planner."""

    def __init__(
        self, params: RobotParams, board: BoardSpec | None = None, dynamics: ArmDynamics | None = None
    ):
        self.params = params
        self.kin = ArmKinematics.from_params(params)
        self.dyn = dynamics or ArmDynamics(params)
        self.board = board or load_board()
        self.collisions = CollisionChecker(params, self.board)
        self.limits = {
            "velocity": params.velocity_limits(),
            "acceleration": params.acceleration_limits(),
            "torque": params.torque_limits(),
        }

    def verify(
        self, plan: Plan, rate_hz: float = VERIFY_RATE_HZ, check_collisions: bool = True
    ) -> VerificationReport:
        t, q, qd, qdd = plan.sample(rate_hz)
        lim = self.params.limits
        names = self.params.joint_names
        phase_of = plan.phase_index(t)
        failures = []

        def fail(constraint: str, i: int, excess: float, message: str) -> None:
            phase = plan.phases[int(phase_of[i])].name
            failures.append(
                Failure(
                    constraint, phase, float(t[i]), float(excess), f"{message} ({phase}, t = {t[i]:.3f} s)"
                )
            )

        below, above = q - lim.lower, lim.upper - q
        margin = np.min(np.minimum(below, above), axis=0)
        if np.any(margin < -LIMIT_TOL):
            j = int(np.argmin(margin))
            i = int(np.argmin(np.minimum(below[:, j], above[:, j])))
            fail("joint_limits", i, -margin[j], f"{names[j]} leaves its range by {-margin[j]:.2e} rad")
        tau = self.dyn.inverse_dynamics_along(q, qd, qdd)
        values = {"velocity": qd, "acceleration": qdd, "torque": tau}
        peaks = {k: np.max(np.abs(v), axis=0) for k, v in values.items()}
        ratio = {}
        for name, v in values.items():
            r = np.abs(v) / self.limits[name]
            ratio[name] = float(r.max())
            if r.max() > 1.0 + 1e-9:
                i, j = np.unravel_index(np.argmax(r), r.shape)
                excess = abs(v[i, j]) - self.limits[name][j]
                fail(
                    name,
                    i,
                    excess,
                    f"{names[j]} {name} {abs(v[i, j]):.4g} is {(r[i, j] - 1) * 100:.2f}% over its limit",
                )
        deviation, angle, i_dev = self._line_errors(plan, t, q)
        clearance_m = self.board.clearance_m(self.params.tool.peg_radius_m)
        if deviation > clearance_m:
            fail(
                "insertion_deviation",
                i_dev,
                deviation - clearance_m,
                f"the tool leaves the axis by {deviation * 1000:.3f} mm",
            )
        min_d, pairs = COLLISION_QUERY_M, []
        if check_collisions:
            min_d, pairs, first = self._collision_sweep(plan, q, rate_hz)
            if pairs:
                fail("collision", first, -min_d, f"contact {', '.join(pairs)}, {-min_d * 1000:.2f} mm deep")
        rest_tol = 1e-6
        starts = bool(np.all(np.abs(qd[0]) < rest_tol))
        ends = bool(np.all(np.abs(qd[-1]) < rest_tol))
        if not starts:
            fail("rest", 0, float(np.abs(qd[0]).max()), "the plan does not start at rest")
        if not ends:
            fail("rest", len(t) - 1, float(np.abs(qd[-1]).max()), "the plan does not end at rest")
        return VerificationReport(
            passed=not failures,
            failures=failures,
            joint_limit_margin_rad=margin,
            velocity_peak=peaks["velocity"],
            acceleration_peak=peaks["acceleration"],
            torque_peak_nm=peaks["torque"],
            limits=self.limits,
            peak_ratio=ratio,
            insertion_deviation_m=deviation,
            axis_angle_error_rad=angle,
            min_clearance_m=float(min_d),
            collision_pairs=pairs,
            starts_at_rest=starts,
            ends_at_rest=ends,
        )

    def verify_frames(
        self, plan: Plan, frames: ServoFrames, margin_m: float, check_collisions: bool = True
    ) -> ExecutionCheck:
        """Where the servos' frames settle (`frames.q_settled`: counts, sag and play), with
        `margin_m` (m) kept for the executed motion: the peg, tip and root, within the hole's
        clearance less the margin; in the hole (`frames.in_hole`) its foreseen path from the
        hole's axis (`plan.hole`), elsewhere on the line phases the settled peg across the
        line from where the plan puts it (whose own distance from the axis `verify` checks:
        "peg_clearance"),
        and, with the board modelled (`check_collisions`, the hole at
        `plan.hole`), every other arm body at least the margin from the board from the
        mouth in and back (the INSERTION phases: "body_clearance")."""
        failures = []
        names = [p.name for p in plan.phases]
        idx = plan.phase_index(frames.t)
        L = self.params.tool.peg_length_m

        def peg(q):  # tip and root (m, in B)
            tips = self.kin.tool_point(q)
            return tips, tips - L * self.kin.tool_direction(q)

        settled, planned = peg(frames.q_settled), peg(frames.q_planned)
        stray, i_stray = 0.0, 0
        foreseen = frames.in_hole if frames.q_path is not None else np.zeros(len(frames.t), dtype=bool)
        for i, phase in enumerate(plan.phases):
            m = (idx == i) & ~foreseen  # where the path is foreseen, it is checked instead
            if phase.line is None or not m.any():
                continue
            d = phase.line[1]
            for a, b in zip(settled, planned, strict=True):
                rel = a[m] - b[m]  # where the frames leave the peg, from where the plan puts it
                lateral = np.linalg.norm(rel - np.outer(rel @ d, d), axis=1)
                if lateral.max() > stray:
                    stray, i_stray = float(lateral.max()), int(np.flatnonzero(m)[np.argmax(lateral)])
        path_stray, what = None, "settled peg"
        if frames.q_path is not None and frames.in_hole.any():
            path_stray, i_path = self._path_stray(plan, frames)
            if path_stray > stray:
                stray, i_stray, what = path_stray, i_path, "peg's foreseen path"
        room = self.board.clearance_m(self.params.tool.peg_radius_m)
        if stray + margin_m > room:
            failures.append(
                Failure(
                    "peg_clearance",
                    names[idx[i_stray]],
                    float(frames.t[i_stray]),
                    stray + margin_m - room,
                    f"the {what} strays {stray * 1e3:.2f} mm from the axis, and the servos' "
                    f"{margin_m * 1e3:.2f} mm margin leaves no room in the {room * 1e3:.2f} mm "
                    f"clearance ({names[idx[i_stray]]}, t = {frames.t[i_stray]:.3f} s)",
                )
            )
        clearance = None
        if check_collisions:
            self.collisions.set_hole(plan.hole)
            inside = np.flatnonzero(
                np.isin(idx, [i for i, p in enumerate(plan.phases) if p.name in INSERTION])
            )
            clearance, k = self.collisions.board_clearance(frames.q_settled[inside])
            i_near = None if k is None else int(inside[k])
            if clearance < margin_m:
                where = names[idx[i_near]]
                failures.append(
                    Failure(
                        "body_clearance",
                        where,
                        float(frames.t[i_near]),
                        margin_m - clearance,
                        f"the arm comes {clearance * 1e3:.2f} mm from the board, within the servos' "
                        f"{margin_m * 1e3:.2f} mm margin ({where}, t = {frames.t[i_near]:.3f} s)",
                    )
                )
        return ExecutionCheck(stray, clearance, margin_m, failures, path_stray)

    def _path_stray(self, plan: Plan, frames: ServoFrames) -> tuple[float, int]:
        """The largest distance (m) across the hole's axis (`plan.hole`: for a line after the
        visual servo, the axis the servo saw) of the peg on the frames' foreseen path in the
        hole, and the frame it is met in: the tip's from the axis, the root's from where the
        plan puts it at the same instant plus the planned tip's from the axis (the peg's
        own turn; the model's tool direction may differ from its line's by the joints'
        offsets)."""
        rows = np.flatnonzero(frames.in_hole)
        t = np.minimum(frames.path_times()[rows], plan.duration)
        sq = peg_stray_sq(
            self.kin, self.params.tool.peg_length_m, frames.q_path[rows], plan.evaluate(t), plan.hole
        )
        worst = np.sqrt(np.maximum(sq.max(axis=1), 0.0))
        i = int(np.argmax(worst))
        return float(worst[i]), int(rows[i])

    def _collision_sweep(
        self, plan: Plan, q: np.ndarray, rate_hz: float
    ) -> tuple[float, list[str], int | None]:
        """SceneGraph distances along the samples `q` (at `rate_hz`), checked at
        COLLISION_RATE_HZ (`CollisionChecker.sweep`): the smallest (m, negative in contact),
        the contact pairs in the order met, and the first sample in contact (None without one)."""
        self.collisions.set_hole(plan.hole)
        step = max(1, int(round(rate_hz / COLLISION_RATE_HZ)))
        checked = np.arange(0, len(q), step)
        min_d, pairs, first = self.collisions.sweep(q[checked])
        return min_d, pairs, (None if first is None else int(checked[first]))

    def _line_errors(self, plan: Plan, t: np.ndarray, q: np.ndarray) -> tuple[float, float, int]:
        """Largest distance (m) of the tool from the hole's axis while on a line phase, the
        largest angle (rad) between the tool and the axis there, and the sample of the former."""
        idx = plan.phase_index(t)
        dev = ang = 0.0
        i_dev = 0
        p_T = self.kin.tool_point(q)
        u = self.kin.tool_direction(q)
        for i, phase in enumerate(plan.phases):
            if phase.line is None:
                continue
            m = idx == i
            if not m.any():
                continue
            p0, d = phase.line
            rel = p_T[m] - p0
            lateral = np.linalg.norm(rel - np.outer(rel @ d, d), axis=1)
            if lateral.max() > dev:
                dev = float(lateral.max())
                i_dev = int(np.flatnonzero(m)[np.argmax(lateral)])
            cosang = np.clip(np.abs(u[m] @ d), -1.0, 1.0)
            ang = max(ang, float(np.max(np.arccos(cosang))))
        return dev, ang, i_dev
