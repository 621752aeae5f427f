"""Errors raised by `planning`. Each carries the offending values and says what to do."""

from __future__ import annotations

import numpy as np

from pegbot.models.exceptions import EXIT_UNREACHABLE, EXIT_USAGE, PegbotError


class PlanningError(PegbotError):
    """Base of every error raised by `planning` (exit 1)."""


class InvalidInputError(PlanningError, ValueError):
    """An input is NaN, infinite or of the wrong shape (exit 2)."""

    exit_status = EXIT_USAGE

    def __init__(self, name: str, value: object, reason: str = "must be finite numbers"):
        self.name = name
        self.value = value
        super().__init__(f"{name} {reason}, got {value!r}")


class UnreachableError(PlanningError):
    """A tool target lies outside the arm's reach.

    Attributes:
        p_BT: the target (m, base frame); phi: its pitch (rad);
        miss_m: how far (m) the wrist point lies outside the two-link annulus, for the
        closest branch (front or back reach).
    """

    exit_status = EXIT_UNREACHABLE

    def __init__(self, p_BT: np.ndarray, phi: float, miss_m: float):
        self.p_BT = np.asarray(p_BT, dtype=float)
        self.phi = float(phi)
        self.miss_m = float(miss_m)
        super().__init__(
            f"target p_BT={np.round(self.p_BT, 6).tolist()} m with pitch {self.phi:.4f} rad is "
            f"out of reach by {self.miss_m * 1000:.2f} mm; move it closer or change the pitch"
        )


class OutsideJointLimitsError(PlanningError):
    """Every inverse-kinematics solution of a target breaks a joint limit.

    Attributes: p_BT (m), phi (rad), solutions (the real ones), excess_rad (how far the
    least-bad solution lies outside its limits).
    """

    exit_status = EXIT_UNREACHABLE

    def __init__(self, p_BT: np.ndarray, phi: float, solutions: list, excess_rad: float):
        self.p_BT = np.asarray(p_BT, dtype=float)
        self.phi = float(phi)
        self.solutions = solutions
        self.excess_rad = float(excess_rad)
        super().__init__(
            f"target p_BT={np.round(self.p_BT, 6).tolist()} m with pitch {self.phi:.4f} rad is "
            f"reachable only outside the joint limits (by {self.excess_rad:.4f} rad at best); "
            "choose another pitch or move the target"
        )


class InfeasiblePlanError(PlanningError):
    """No plan satisfies every limit.

    Attributes:
        constraint: which limit fails ("reach", "joint_limits", "axis", "torque",
            "velocity", "acceleration", "collision", ...).
        phase: the plan phase where it fails ("approach", "insert", ...).
        t: time (s) into the plan where it fails, when a timing exists, else None.
        excess: by how much it fails, in the constraint's unit (N m, m, rad ...).
        joint: the joint at fault, when one is.
    """

    exit_status = EXIT_UNREACHABLE

    def __init__(
        self,
        message: str,
        *,
        constraint: str,
        phase: str,
        t: float | None = None,
        excess: float | None = None,
        joint: str | None = None,
    ):
        self.constraint = constraint
        self.phase = phase
        self.t = None if t is None else float(t)
        self.excess = None if excess is None else float(excess)
        self.joint = joint
        super().__init__(message)

    def to_json(self) -> dict:
        return {
            "error": "infeasible",
            "message": str(self),
            "constraint": self.constraint,
            "phase": self.phase,
            "t": self.t,
            "excess": self.excess,
            "joint": self.joint,
        }


class CalibrationError(PlanningError):
    """A kinematic calibration cannot give a trustworthy result.

    Attributes:
        reason: what went wrong ("views", "converge", "residual", "observability").
        value: the offending figure (views in sight, RMS residual px, ...); limit: the bound
            it broke.
    """

    def __init__(self, message: str, *, reason: str, value: float | None = None, limit: float | None = None):
        self.reason = reason
        self.value = None if value is None else float(value)
        self.limit = None if limit is None else float(limit)
        super().__init__(message)

    def to_json(self) -> dict:
        return {
            "error": "calibration",
            "message": str(self),
            "reason": self.reason,
            "value": self.value,
            "limit": self.limit,
        }


class NumericalIKError(PlanningError):
    """Drake's numerical IK found no joint angles for a tool target from any of its starts.

    Attributes: p_BT (m), d_B (the tool axis asked, unit), starts (how many were tried),
    best_miss_m and best_axis_miss_rad (the nearest a start came: its tool point, m, and
    its axis, rad; inf where no start converged)."""

    exit_status = EXIT_UNREACHABLE

    def __init__(self, p_BT, d_B, starts: int, best_miss_m: float, best_axis_miss_rad: float):
        self.p_BT = np.asarray(p_BT, dtype=float)
        self.d_B = np.asarray(d_B, dtype=float)
        self.starts = int(starts)
        self.best_miss_m = float(best_miss_m)
        self.best_axis_miss_rad = float(best_axis_miss_rad)
        super().__init__(
            f"no joint angles put the tool at p_BT={np.round(self.p_BT, 6).tolist()} m along "
            f"{np.round(self.d_B, 4).tolist()} from {self.starts} starts (the nearest "
            f"{self.best_miss_m * 1000:.3g} mm and {self.best_axis_miss_rad:.3g} rad off): move the "
            "target into reach, ask for another tool direction or try more starts"
        )
