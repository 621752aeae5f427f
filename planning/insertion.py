"""Insertion plans: approach, a straight insertion along the hole's axis, dwell, retract, return.

Inputs in the arm's base frame B: the hole's mouth p_BH (m) and its axis (unit, into the
hole). The arm (yaw + three pitch joints) can only point its tool radially, so the axis'
line must cross the yaw axis; `axis_miss_m` says by how much it does not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pegbot.models import RobotParams
from pegbot.planning.defaults import DEPTH_M, STANDOFF_M
from pegbot.planning.dynamics import ArmDynamics
from pegbot.planning.exceptions import InfeasiblePlanError, InvalidInputError
from pegbot.planning.kinematics import BRANCHES, ArmKinematics
from pegbot.planning.trajectories import Limits, PhaseTrajectory, spline_path, time_parameterize

AXIS_MISS_TOL_M = 1e-4  # default: an axis that misses the yaw axis by less is followed radially
LINE_STEP_M = 1e-3  # IK sample spacing along the insertion line
JOINT_MOVE_GRID = 80
LINE_GRID = 150
# the capped tool speed starts this far before the mouth and holds this far out of it (m):
# the servos' lag behind a fast approach (planning.servo_response) settles before the peg
# meets the hole
CAPPED_BEFORE_MOUTH_M = 0.01
MAX_JOINT_STEP_RAD = 0.2  # a larger jump between line samples is a branch flip


@dataclass(frozen=True)
class HoleTarget:
    """A hole: mouth centre p_BH (m) and unit axis axis_B into the hole, in frame B."""

    p_BH: np.ndarray
    axis_B: np.ndarray

    @classmethod
    def make(cls, p_BH, axis_B=None) -> HoleTarget:
        """Validate; without an axis, the horizontal radial one (pointing away from the yaw axis)."""
        p = np.asarray(p_BH, dtype=float).reshape(-1)
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise InvalidInputError("hole", p_BH, "must be 3 finite numbers (m)")
        if axis_B is None:
            h = math.hypot(p[0], p[1])
            if h < 1e-9:
                raise InvalidInputError("hole", p_BH, "lies on the yaw axis: give its axis")
            a = np.array([p[0] / h, p[1] / h, 0.0])
        else:
            a = np.asarray(axis_B, dtype=float).reshape(-1)
            if a.shape != (3,) or not np.all(np.isfinite(a)) or np.linalg.norm(a) < 1e-9:
                raise InvalidInputError("axis", axis_B, "must be 3 finite numbers, not all zero")
            a = a / np.linalg.norm(a)
        return cls(p, a)


def axis_miss_m(p_BH: np.ndarray, axis_B: np.ndarray) -> float:
    """Distance (m) between the hole's axis line and the arm's yaw axis (z of B).

    A vertical axis can always be followed (the tool points up or down at any yaw): 0.
    """
    a = np.asarray(axis_B, dtype=float)
    n = np.array([-a[1], a[0], 0.0])  # z x a
    norm = np.linalg.norm(n)
    if norm < 1e-9:
        return 0.0
    return float(abs(np.dot(p_BH, n)) / norm)


@dataclass(frozen=True)
class InsertionRequest:
    """What to plan. Lengths in m, times in s, speeds in m/s, angles in rad."""

    hole: HoleTarget
    q_start: np.ndarray
    standoff_m: float = STANDOFF_M
    depth_m: float = DEPTH_M
    dwell_s: float = 0.3
    tool_speed_cap_m_s: float = 0.03
    free_pitch_rad: float = 0.2
    axis_given: bool = True  # False: the axis' pitch is free within +-free_pitch_rad
    axis_miss_tol_m: float = AXIS_MISS_TOL_M  # followed along the radial line through the mouth


@dataclass(frozen=True)
class LineMiss:
    """Why one branch cannot follow the insertion line: `kind` "reach" (excess in m) or
    "joint_limits" (rad), at `s_m` (m) along the line, on `branch`."""

    kind: str
    excess: float
    s_m: float
    branch: str


@dataclass(frozen=True)
class LineOption:
    """One way to follow the insertion line: its direction (unit, in B), the tool's pitch
    phi (rad), the IK branch, the samples s (m along the line from p0, m) and their joint
    angles q_line (N, 4) rad."""

    direction: np.ndarray
    phi: float
    branch: str
    s: np.ndarray
    p0: np.ndarray
    q_line: np.ndarray


@dataclass
class PlanPhase:
    """One phase of a plan; `line` = (p_start (m), direction) for straight tool motions."""

    name: str
    t_start: float
    traj: PhaseTrajectory
    line: tuple[np.ndarray, np.ndarray] | None = None
    inside_m: tuple[float, float] | None = None  # stretch of the line inside the hole (m)

    @property
    def t_end(self) -> float:
        return self.t_start + self.traj.duration


@dataclass
class Plan:
    """A timed insertion plan: phases back to back, starting and ending at rest."""

    phases: list[PlanPhase]
    hole: HoleTarget
    standoff_m: float
    depth_m: float
    branch: str
    phi: float

    @property
    def duration(self) -> float:
        return self.phases[-1].t_end

    def phase_index(self, t: np.ndarray) -> np.ndarray:
        ends = np.array([p.t_end for p in self.phases])
        return np.minimum(np.searchsorted(ends, np.asarray(t, dtype=float), side="left"), len(ends) - 1)

    def evaluate(self, t: np.ndarray | float, order: int = 0) -> np.ndarray:
        """q (rad), qd (rad/s) or qdd (rad/s^2) at times t (s), shape (..., 4)."""
        t = np.asarray(t, dtype=float)
        flat = np.atleast_1d(t).ravel()
        out = np.empty((flat.size, 4))
        idx = self.phase_index(flat)
        for i, phase in enumerate(self.phases):
            m = idx == i
            if m.any():
                out[m] = phase.traj(flat[m] - phase.t_start, order)
        return out.reshape(t.shape + (4,))

    def sample(self, rate_hz: float = 100.0) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """t (s), q (rad), qd (rad/s), qdd (rad/s^2) at `rate_hz` (Hz), ending exactly at the
        plan's end."""
        n = max(2, int(math.ceil(self.duration * rate_hz)) + 1)
        t = np.linspace(0.0, self.duration, n)
        q, qd, qdd = (np.empty((n, 4)) for _ in range(3))
        idx = self.phase_index(t)
        for i, phase in enumerate(self.phases):
            m = idx == i
            if m.any():
                q[m], qd[m], qdd[m] = phase.traj.states(t[m] - phase.t_start)
        return t, q, qd, qdd

    def phase_table(self) -> list[dict]:
        return [{"name": p.name, "t_start": p.t_start, "t_end": p.t_end} for p in self.phases]


def _timeline(items: list[tuple]) -> list[PlanPhase]:
    """(name, trajectory, line, inside) items back to back from t = 0."""
    phases, t = [], 0.0
    for name, traj, line, inside in items:
        phases.append(PlanPhase(name, t, traj, line, inside))
        t += traj.duration
    return phases


class InsertionPlanner:
    """Plans time-optimal, servo-limited insertions for the arm."""

    def __init__(
        self, params: RobotParams, dynamics: ArmDynamics | None = None, limits: Limits | None = None
    ):
        self.params = params
        self.kin = ArmKinematics.from_params(params)
        self.dyn = dynamics or ArmDynamics(params)
        self.limits = limits or Limits(
            velocity=params.velocity_limits(),
            acceleration=params.acceleration_limits(),
            torque=params.torque_limits(),
        )
        self.joint_names = params.joint_names

    # ------------------------------------------------------------- geometry
    def _line_samples(self, request: InsertionRequest, direction: np.ndarray):
        L = request.standoff_m + request.depth_m
        n = max(3, int(math.ceil(L / LINE_STEP_M)) + 1)
        s = np.linspace(0.0, L, n)
        s = np.union1d(s, [request.standoff_m])
        p0 = request.hole.p_BH - request.standoff_m * direction
        return s, p0, p0[None, :] + s[:, None] * direction[None, :]

    def line_options(self, request: InsertionRequest):
        """A LineOption for every kinematically feasible way to follow the line, and the
        LineMiss of those that are not."""
        hole = request.hole
        a = hole.axis_B
        miss = axis_miss_m(hole.p_BH, a)
        if miss > request.axis_miss_tol_m:
            raise InfeasiblePlanError(
                f"the hole's axis misses the arm's yaw axis by {miss * 1000:.2f} mm: the tool can only "
                "point radially; move the base until the axis crosses the yaw axis",
                constraint="axis",
                phase="insert",
                excess=miss,
            )
        h_a = math.hypot(a[0], a[1])
        if request.axis_given:
            directions = [a]
        else:
            pitches = np.linspace(-request.free_pitch_rad, request.free_pitch_rad, 5)
            directions = [np.array([a[0] * math.cos(t), a[1] * math.cos(t), math.sin(t)]) for t in pitches]
        options, errors = [], []
        for d in directions:
            if h_a > 1e-9:
                # exactly radial: horizontal part along the line from the yaw axis to the hole
                ph = hole.p_BH[:2]
                u = ph / np.linalg.norm(ph) if np.linalg.norm(ph) > 1e-12 else d[:2] / np.linalg.norm(d[:2])
                u = u * np.sign(np.dot(u, d[:2]) or 1.0)
                d = np.array([*(u * math.hypot(d[0], d[1])), d[2]])
            s, p0, pts = self._line_samples(request, d)
            phi_front = math.atan2(d[2], math.hypot(d[0], d[1]))
            yaw_p = math.atan2(hole.p_BH[1], hole.p_BH[0])
            for phi in (phi_front, math.pi - phi_front):
                # exactly one reach (front: yaw toward the hole; back: turned by pi) points the
                # tool along d with this pitch
                reach = next(
                    (
                        r
                        for r in (0, 1)
                        if np.allclose(
                            [
                                math.cos(phi) * math.cos(yaw_p + r * math.pi),
                                math.cos(phi) * math.sin(yaw_p + r * math.pi),
                                math.sin(phi),
                            ],
                            d,
                            atol=1e-9,
                        )
                    ),
                    None,
                )
                if reach is None:
                    continue
                q, real, within, miss = self.kin.ik_batch(
                    pts, np.full(len(s), phi), float(request.q_start[0])
                )
                reach_miss = miss[:, reach]
                for b in (2 * reach, 2 * reach + 1):
                    if not real[:, b].all():
                        i = int(np.argmax(reach_miss))
                        errors.append(LineMiss("reach", float(reach_miss[i]), float(s[i]), BRANCHES[b]))
                        continue
                    qb = q[:, b]
                    if not within[:, b].all():
                        i = int(np.argmin(within[:, b]))
                        excess = -float(self.params.limits.margin(qb[i]))
                        errors.append(LineMiss("joint_limits", excess, float(s[i]), BRANCHES[b]))
                        continue
                    if np.max(np.abs(np.diff(qb, axis=0))) > MAX_JOINT_STEP_RAD:
                        continue
                    options.append(LineOption(d, phi, BRANCHES[b], s, p0, qb))
        return options, errors

    # ------------------------------------------------------------- planning
    def _joint_move(self, q0, q1, phase: str) -> PhaseTrajectory:
        q0, q1 = np.asarray(q0, float), np.asarray(q1, float)
        if np.max(np.abs(q1 - q0)) < 1e-9:
            return PhaseTrajectory.hold(q0, 0.0)
        s = np.linspace(0.0, 1.0, 5)
        path = spline_path(s, q0[None, :] + s[:, None] * (q1 - q0)[None, :])
        return time_parameterize(
            path,
            self.limits,
            self.dyn.inverse_dynamics_along,
            gridpoints=JOINT_MOVE_GRID,
            phase=phase,
            joint_names=self.joint_names,
        )

    def _line_move(self, s, q_line, inside_from: float, inside_to: float, cap: float, phase: str):
        path = spline_path(s, q_line)
        slow_from = max(s[0], inside_from - CAPPED_BEFORE_MOUTH_M)
        slow_to = min(s[-1], inside_to + CAPPED_BEFORE_MOUTH_M)

        def cap_at(si: np.ndarray) -> np.ndarray:
            return np.where((slow_from - 1e-9 <= si) & (si <= slow_to + 1e-9), cap, math.inf)

        grid = np.union1d(np.linspace(s[0], s[-1], LINE_GRID), [slow_from, inside_from, inside_to, slow_to])
        return time_parameterize(
            path,
            self.limits,
            self.dyn.inverse_dynamics_along,
            tool_speed=(np.ones_like, cap_at),
            gridpoints=grid,
            phase=phase,
            joint_names=self.joint_names,
        )

    def _insert_to_return(
        self,
        s,
        q_line,
        p0,
        d,
        inside: tuple[float, float],
        dwell_s: float,
        cap: float,
        q_return,
        approach=None,
    ) -> list[tuple]:
        """insert -> dwell -> retract -> return along the line p0 + s d (s in m, q_line its
        IK samples), inside the hole over s in `inside` (m) at the capped tool speed (m/s).
        `approach`: the move from q_return to the line's start, when there was one (the
        return is then that move backwards)."""
        L = s[-1]
        depth = inside[1] - inside[0]
        insert = self._line_move(s, q_line, *inside, cap, "insert")
        # the retract is the insertion backwards (the limits and the cap are symmetric in
        # time, so is its fastest timing) unless the dynamics are not
        retract = (
            insert.reversed()
            if self.dyn.time_reversible
            else self._line_move(L - s[::-1], q_line[::-1], 0.0, depth, cap, "retract")
        )
        back = approach.reversed() if approach is not None and self.dyn.time_reversible else None
        return [
            ("insert", insert, (p0, d), inside),
            ("dwell", PhaseTrajectory.hold(q_line[-1], dwell_s), None, None),
            ("retract", retract, (p0 + L * d, -d), (0.0, depth)),
            (
                "return",
                back if back is not None else self._joint_move(q_line[0], q_return, "return"),
                None,
                None,
            ),
        ]

    def _build(self, request: InsertionRequest, o: LineOption) -> Plan:
        approach = self._joint_move(request.q_start, o.q_line[0], "approach")
        phases = _timeline(
            [
                ("approach", approach, None, None),
                *self._insert_to_return(
                    o.s,
                    o.q_line,
                    o.p0,
                    o.direction,
                    (request.standoff_m, o.s[-1]),
                    request.dwell_s,
                    request.tool_speed_cap_m_s,
                    request.q_start,
                    approach,
                ),
            ]
        )
        # the axis followed: the hole's own, or the chosen one when the pitch was free
        hole = HoleTarget(request.hole.p_BH, o.direction)
        return Plan(phases, hole, request.standoff_m, request.depth_m, o.branch, o.phi)

    def plan_line_from(
        self,
        q0: np.ndarray,
        length_m: float,
        inside_m: float,
        q_return: np.ndarray,
        dwell_s: float = 0.3,
        tool_speed_cap_m_s: float = 0.03,
        direction_B: np.ndarray | None = None,
        hole: HoleTarget | None = None,
    ) -> Plan:
        """Insert straight from configuration q0 (where a visual servo left it) along
        `direction_B` (unit, in B; default: the tool's own axis), the tool's pitch held:
        `length_m` in total, the last `inside_m` of it inside the hole at the capped speed;
        dwell, retract the same way, return to q_return. The plan's hole is `hole`, as the
        servo saw it (default: the line itself, its mouth `inside_m` before its end)."""
        q0 = np.asarray(q0, dtype=float)
        p0 = self.kin.tool_point(q0)
        d = self.kin.tool_direction(q0) if direction_B is None else np.asarray(direction_B, dtype=float)
        if not np.isclose(np.linalg.norm(d), 1.0, atol=1e-6):
            raise ValueError(f"direction_B must be a unit vector, got {d.tolist()}")
        phi = float(self.kin.pitch(q0))
        n = max(3, int(math.ceil(length_m / LINE_STEP_M)) + 1)
        s = np.union1d(np.linspace(0.0, length_m, n), [length_m - inside_m])
        pts = p0[None, :] + s[:, None] * d[None, :]
        q, real, within, _ = self.kin.ik_batch(pts, np.full(len(s), phi), float(q0[0]))
        b = int(
            np.nanargmin(np.where(real[0], np.linalg.norm(np.nan_to_num(q[0], nan=1e9) - q0, axis=1), np.inf))
        )
        if not (real[:, b].all() and within[:, b].all()):
            i = int(np.argmin(real[:, b] & within[:, b]))
            raise InfeasiblePlanError(
                f"the insertion along the tool's axis leaves the reach or the joint limits "
                f"{s[i] * 1000:.1f} mm in",
                constraint="reach" if not real[i, b] else "joint_limits",
                phase="insert",
            )
        q_line = q[:, b]
        q_line[0] = q0
        if np.max(np.abs(np.diff(q_line, axis=0))) > MAX_JOINT_STEP_RAD:
            raise InfeasiblePlanError(
                "the insertion line crosses a singularity", constraint="joint_limits", phase="insert"
            )
        phases = _timeline(
            self._insert_to_return(
                s, q_line, p0, d, (length_m - inside_m, length_m), dwell_s, tool_speed_cap_m_s, q_return
            )
        )
        if hole is None:
            hole = HoleTarget(p0 + (length_m - inside_m) * d, d)
        return Plan(phases, hole, length_m - inside_m, inside_m, BRANCHES[b], phi)

    def plan(self, request: InsertionRequest) -> Plan:
        """The shortest feasible plan over the IK branches (and pitches, when free).

        Raises InfeasiblePlanError (which limit, where, by how much); never returns None.
        """
        q_start = np.asarray(request.q_start, dtype=float)
        if q_start.shape != (4,) or not np.all(np.isfinite(q_start)):
            raise InvalidInputError("q_start", request.q_start, "must be 4 finite angles (rad)")
        if not self.params.limits.contains(q_start):
            excess = -float(self.params.limits.margin(q_start))
            raise InfeasiblePlanError(
                f"the start configuration {np.round(q_start, 4).tolist()} rad is outside the joint "
                f"limits by {excess:.4f} rad",
                constraint="joint_limits",
                phase="approach",
                t=0.0,
                excess=excess,
            )
        for name in ("standoff_m", "depth_m", "dwell_s", "tool_speed_cap_m_s"):
            v = getattr(request, name)
            if not (math.isfinite(v) and v >= 0.0) or (name == "tool_speed_cap_m_s" and v <= 0.0):
                raise InvalidInputError(name, v, "must be a finite, non-negative number")
        options, errors = self.line_options(request)
        if not options:
            raise self._kinematic_failure(request, errors)
        best, failures = None, []
        for option in options:
            try:
                plan = self._build(request, option)
            except InfeasiblePlanError as e:
                failures.append(e)
                continue
            if best is None or plan.duration < best.duration:
                best = plan
        if best is None:
            raise failures[0]
        return best

    def _kinematic_failure(self, request: InsertionRequest, errors) -> InfeasiblePlanError:
        if not errors:
            return InfeasiblePlanError(
                "no inverse-kinematics branch follows the insertion line continuously",
                constraint="joint_limits",
                phase="insert",
            )
        limit_errors = [e for e in errors if e.kind == "joint_limits"]
        worst = min(limit_errors or errors, key=lambda e: e.excess)
        kind, excess, s_at, branch = worst.kind, worst.excess, worst.s_m, worst.branch
        phase = "approach" if s_at <= 1e-12 else "insert"
        where = "the pre-insert pose" if s_at <= 1e-12 else f"{s_at * 1000:.1f} mm along the insertion line"
        if kind == "reach":
            size = f"{excess * 1000:.1f} mm" if excess < 1.0 else f"{excess:.2f} m"
            msg = f"{where} is {size} beyond the arm's reach"
        else:
            msg = f"{where} needs a joint {excess:.4f} rad beyond its limit ({branch})"
        return InfeasiblePlanError(
            msg + "; move the hole or the car",
            constraint=kind,
            phase=phase,
            excess=excess,
        )
