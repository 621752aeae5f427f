"""Forward and analytic inverse kinematics of the yaw + three-pitch arm (standard DH).

Frames: B the arm's base, E the last DH frame (end of l4), T the tool point, fixed in E
at p_ET = (x, y, 0). Angles in rad, lengths in m. The pitch phi = q2 + q3 + q4 is the
angle of E's x axis above the horizontal, measured in the arm's plane.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from pegbot.models import DHParameters, JointLimits, RobotParams
from pegbot.planning.exceptions import InvalidInputError, OutsideJointLimitsError, UnreachableError

BRANCHES = ("front-elbow-down", "front-elbow-up", "back-elbow-down", "back-elbow-up")
LIMIT_TOL_RAD = 1e-9
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class IKSolution:
    """One real inverse-kinematics solution: joint angles (rad) and its branch."""

    q: np.ndarray
    within_limits: bool
    branch: str


@dataclass(frozen=True)
class IKResult:
    """Every real solution of one target, and the one chosen (within limits)."""

    q: np.ndarray
    phi: float
    solutions: list[IKSolution]
    branch: str


def _finite(name: str, value, shape_tail: tuple[int, ...] = ()) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if shape_tail and arr.shape[-len(shape_tail) :] != shape_tail:
        raise InvalidInputError(name, value, f"must have shape (..., {', '.join(map(str, shape_tail))})")
    if not np.all(np.isfinite(arr)):
        raise InvalidInputError(name, value)
    return arr


class _Ops(NamedTuple):
    """The arithmetic the closed form runs on: `math` for one target, numpy for many."""

    hypot: Callable
    atan2: Callable
    sqrt: Callable
    acos: Callable
    cos: Callable
    sin: Callable
    select: Callable
    clip_unit: Callable


_SCALAR = _Ops(
    math.hypot,
    math.atan2,
    math.sqrt,
    math.acos,
    math.cos,
    math.sin,
    lambda c, a, b: a if c else b,
    lambda x: 1.0 if x > 1.0 else (-1.0 if x < -1.0 else x),
)
_ARRAY = _Ops(
    np.hypot, np.arctan2, np.sqrt, np.arccos, np.cos, np.sin, np.where, lambda x: np.clip(x, -1.0, 1.0)
)


def closed_form(ops: _Ops, consts: tuple, X, Y, Z, phi, yaw_on_axis):
    """The arm's closed-form inverse kinematics, the one core of every IK path.

    `consts` = (l1, l4 + x_ET, y_ET, l2, l3, l0) in m (l0: the shoulder axis ahead of the
    yaw axis); X, Y, Z
    the tool point in B (m), phi its pitch (rad), as floats (ops `_SCALAR`) or arrays
    (`_ARRAY`). Returns, for the front and the back reach, (q1, reachable, dist2, elbows):
    q1 the yaw (rad), dist2 the squared shoulder-to-wrist distance (m^2), elbows the
    (q2, q3) pairs (rad) of elbow down and up. Angles are not yet wrapped into the joints'
    ranges; where a reach is out of the annulus its angles are those of the nearest pose
    (arrays) or it has no elbows (floats).
    """
    l1, lx, oy, l2, l3, l0 = consts
    hypot, atan2, sqrt, acos, cos, sin, select, clip_unit = ops
    h = hypot(X, Y)
    yaw = select(h > 1e-12, atan2(Y, X), yaw_on_axis)
    cphi, sphi = cos(phi), sin(phi)
    # Wrist (joint 4) from the shoulder in the arm plane, signed radius: + front reach, -
    # back reach (the shoulder ahead of the yaw axis by l0 in either plane).
    zw = Z - l1 - lx * sphi - oy * cphi
    r0 = oy * sphi - lx * cphi
    out = []
    for rw, q1 in ((h + r0 - l0, yaw), (r0 - h - l0, yaw + math.pi)):
        dist2 = rw * rw + zw * zw
        D = (dist2 - l2 * l2 - l3 * l3) / (2.0 * l2 * l3)
        ok = abs(D) <= 1.0 + 1e-12
        if ok is False:  # one target (floats), out of this reach: no elbows to solve
            out.append((q1, ok, dist2, ()))
            continue
        D = clip_unit(D)
        a_w = atan2(zw, rw)
        q3 = acos(D)
        t = atan2(l3 * sqrt(1.0 - D * D), l2 + l3 * D)
        out.append((q1, ok, dist2, ((a_w - t, q3), (a_w + t, -q3))))
    return out


class ArmKinematics:
    """Kinematics of the arm from its DH table, joint limits and tool offset."""

    def __init__(self, dh: DHParameters, limits: JointLimits, p_ET: tuple[float, float] = (0.0, 0.0)):
        self.dh = dh
        self.limits = limits
        self.p_ET = (float(p_ET[0]), float(p_ET[1]))
        self._alpha = np.array(dh.alpha)
        self._a = np.array(dh.a)
        self._d = np.array(dh.d)
        self._lo = tuple(float(x) - LIMIT_TOL_RAD for x in limits.lower)
        self._hi = tuple(float(x) + LIMIT_TOL_RAD for x in limits.upper)
        self._ik_consts = (dh.l1, dh.l4 + self.p_ET[0], self.p_ET[1], dh.l2, dh.l3, dh.l0)

    @classmethod
    def from_params(cls, params: RobotParams) -> ArmKinematics:
        return cls(params.dh, params.limits, params.tool.p_ET)

    # ----------------------------------------------------------------- forward
    def link_transforms(self, q: np.ndarray) -> np.ndarray:
        """X_B(i) for i = 1..4 (DH frames after each joint), shape (..., 4, 4, 4)."""
        q = _finite("q", q, (4,))
        ct, st = np.cos(q), np.sin(q)
        ca, sa = np.cos(self._alpha), np.sin(self._alpha)
        A = np.zeros(q.shape[:-1] + (4, 4, 4))
        A[..., 0, 0] = ct
        A[..., 0, 1] = -st * ca
        A[..., 0, 2] = st * sa
        A[..., 0, 3] = self._a * ct
        A[..., 1, 0] = st
        A[..., 1, 1] = ct * ca
        A[..., 1, 2] = -ct * sa
        A[..., 1, 3] = self._a * st
        A[..., 2, 1] = sa
        A[..., 2, 2] = ca
        A[..., 2, 3] = self._d
        A[..., 3, 3] = 1.0
        out = np.empty_like(A)
        out[..., 0, :, :] = A[..., 0, :, :]
        for i in range(1, 4):
            out[..., i, :, :] = out[..., i - 1, :, :] @ A[..., i, :, :]
        return out

    def fk(self, q: np.ndarray) -> np.ndarray:
        """X_BE: pose of E in B (4x4, m), for q (4,) or a batch (N, 4) -> (N, 4, 4)."""
        return self.link_transforms(q)[..., 3, :, :]

    def X_BT(self, q: np.ndarray) -> np.ndarray:
        """Pose of the tool frame T (E moved to p_ET) in B (..., 4, 4)."""
        X = self.fk(q).copy()
        X[..., :3, 3] += X[..., :3, 0] * self.p_ET[0] + X[..., :3, 1] * self.p_ET[1]
        return X

    def tool_point(self, q: np.ndarray) -> np.ndarray:
        """p_BT (m) for q (..., 4), through its closed form (no matrix products)."""
        q = _finite("q", q, (4,))
        dh = self.dh
        c1, s1 = np.cos(q[..., 0]), np.sin(q[..., 0])
        a2 = q[..., 1]
        a3 = a2 + q[..., 2]
        phi = a3 + q[..., 3]
        ox, oy = self.p_ET
        r = dh.l2 * np.cos(a2) + dh.l3 * np.cos(a3) + (dh.l4 + ox) * np.cos(phi) - oy * np.sin(phi) + dh.l0
        z = dh.l1 + dh.l2 * np.sin(a2) + dh.l3 * np.sin(a3) + (dh.l4 + ox) * np.sin(phi) + oy * np.cos(phi)
        return np.stack([r * c1, r * s1, z], axis=-1)

    @staticmethod
    def pitch(q: np.ndarray) -> np.ndarray:
        """phi = q2 + q3 + q4 (rad)."""
        q = np.asarray(q, dtype=float)
        return q[..., 1] + q[..., 2] + q[..., 3]

    @staticmethod
    def tool_direction(q: np.ndarray) -> np.ndarray:
        """Unit direction of the peg (E's x axis) in B: (cos phi cos q1, cos phi sin q1, sin phi)."""
        q = np.asarray(q, dtype=float)
        phi = q[..., 1] + q[..., 2] + q[..., 3]
        return np.stack(
            [np.cos(phi) * np.cos(q[..., 0]), np.cos(phi) * np.sin(q[..., 0]), np.sin(phi)], axis=-1
        )

    def jacobian(self, q: np.ndarray) -> np.ndarray:
        """Geometric Jacobian of the tool point T in B, (6, 4): rows [w_BT; v_BT] (rad/s; m/s)."""
        X = self.link_transforms(q)
        p_T = self.X_BT(q)[:3, 3]
        z = [np.array([0.0, 0.0, 1.0])] + [X[i, :3, 2] for i in range(3)]
        o = [np.zeros(3)] + [X[i, :3, 3] for i in range(3)]
        J = np.zeros((6, 4))
        for i in range(4):
            J[:3, i] = z[i]
            J[3:, i] = np.cross(z[i], p_T - o[i])
        return J

    # ----------------------------------------------------------------- inverse
    def ik_batch(self, p_BT: np.ndarray, phi: np.ndarray, yaw_on_axis: float = 0.0):
        """Every branch for many targets at once.

        Args:
            p_BT: (N, 3) tool points (m). phi: (N,) pitches (rad).
            yaw_on_axis: yaw (rad) used for targets on the yaw axis, where any yaw works.
        Returns:
            q (N, 4, 4) [target, branch (BRANCHES order), joint] in rad, NaN where not real;
            real (N, 4) bool; within (N, 4) bool; miss_m (N, 2) how far (m) the wrist lies
            outside the two-link annulus for the front and the back reach, 0 where reachable.
        """
        p = _finite("p_BT", p_BT, (3,))
        phi = _finite("phi", phi)
        reaches = closed_form(_ARRAY, self._ik_consts, p[..., 0], p[..., 1], p[..., 2], phi, yaw_on_axis)
        shape = np.broadcast_shapes(p.shape[:-1], phi.shape)
        q = np.empty(shape + (4, 4))
        real = np.empty(shape + (4,), dtype=bool)
        miss = np.empty(shape + (2,))
        for reach, (q1, ok, dist2, elbows) in enumerate(reaches):
            miss[..., reach] = self.annulus_miss(np.sqrt(dist2))
            q1 = self._wrap(q1, 0)
            for elbow, (q2, q3) in enumerate(elbows):
                b = 2 * reach + elbow
                q2 = self._wrap(q2, 1)
                q[..., b, 0] = q1
                q[..., b, 1] = q2
                q[..., b, 2] = q3
                q[..., b, 3] = self._wrap(phi - q2 - q3, 3)
                real[..., b] = ok
        q[~real] = np.nan
        tol = LIMIT_TOL_RAD
        within = np.all((q >= self.limits.lower - tol) & (q <= self.limits.upper + tol), axis=-1)
        return q, real, within, miss

    def annulus_miss(self, dist):
        """How far (m) a wrist `dist` (m) from the shoulder lies outside the two-link
        annulus; 0 inside it."""
        l2, l3 = self.dh.l2, self.dh.l3
        return np.maximum(np.maximum(dist - (l2 + l3), abs(l2 - l3) - dist), 0.0)

    def _wrap(self, x: np.ndarray, joint: int) -> np.ndarray:
        """Angle(s) of `joint` moved by a multiple of 2 pi into its range where possible."""
        t = np.mod(x + math.pi, _TWO_PI) - math.pi
        lo, hi = self._lo[joint], self._hi[joint]
        if lo >= -math.pi and hi < math.pi:
            return t
        out = t
        for shift in (_TWO_PI, -_TWO_PI):
            alt = t + shift
            out = np.where((alt >= lo) & (alt <= hi) & ~((out >= lo) & (out <= hi)), alt, out)
        return out

    def _wrap_scalar(self, x: float, joint: int) -> float:
        t = (x + math.pi) % _TWO_PI - math.pi
        lo, hi = self._lo[joint], self._hi[joint]
        if lo <= t <= hi:
            return t
        for alt in (t + _TWO_PI, t - _TWO_PI):
            if lo <= alt <= hi:
                return alt
        return t

    def ik_all(self, p_BT: np.ndarray, phi: float, yaw_on_axis: float = 0.0) -> list[IKSolution]:
        """Every real solution for one target (rad); raises `UnreachableError` when none."""
        try:
            X, Y, Z = (float(v) for v in p_BT)
            phi = float(phi)
        except (TypeError, ValueError):
            raise InvalidInputError("p_BT, phi", (p_BT, phi), "must be 3 numbers and 1 number") from None
        if not (math.isfinite(X) and math.isfinite(Y) and math.isfinite(Z) and math.isfinite(phi)):
            raise InvalidInputError("p_BT, phi", (p_BT, phi))
        lo, hi = self._lo, self._hi
        solutions = []
        misses = []
        reaches = closed_form(_SCALAR, self._ik_consts, X, Y, Z, phi, float(yaw_on_axis))
        for reach, (q1, ok, dist2, elbows) in enumerate(reaches):
            if not ok:
                misses.append(float(self.annulus_miss(math.sqrt(dist2))))
                continue
            q1 = self._wrap_scalar(q1, 0)
            for elbow, (q2, q3) in enumerate(elbows):
                q2 = self._wrap_scalar(q2, 1)
                qs = (q1, q2, q3, self._wrap_scalar(phi - q2 - q3, 3))
                within = all(lo[j] <= qs[j] <= hi[j] for j in range(4))
                solutions.append(IKSolution(np.array(qs), within, BRANCHES[2 * reach + elbow]))
        if not solutions:
            raise UnreachableError(np.array([X, Y, Z]), phi, min(misses))
        return solutions

    def ik(self, p_BT: np.ndarray, phi: float, q_near: np.ndarray | None = None) -> IKResult:
        """The solution inside the joint limits nearest `q_near` (default: the one with the
        best margin to the limits), with every real solution alongside."""
        yaw_on_axis = 0.0
        if q_near is not None:
            q_near = _finite("q_near", q_near, (4,)).reshape(4)
            yaw_on_axis = float(q_near[0])
        solutions = self.ik_all(p_BT, phi, yaw_on_axis)
        inside = [s for s in solutions if s.within_limits]
        if not inside:
            excess = min(-float(self.limits.margin(s.q)) for s in solutions)
            raise OutsideJointLimitsError(p_BT, phi, solutions, excess)
        if len(inside) == 1:
            best = inside[0]
        elif q_near is not None:
            best = min(inside, key=lambda s: float(np.linalg.norm(s.q - q_near)))
        else:
            best = max(inside, key=lambda s: float(self.limits.margin(s.q)))
        return IKResult(best.q, float(phi), solutions, best.branch)

    def ik_nearest(self, p_BT, phi: float, q_near) -> tuple[float, float, float, float]:
        """The solution inside the joint limits nearest `q_near` (rad), as a tuple (rad):
        the same closed form, wrapping and choice as `ik(p_BT, phi, q_near)`, in scalar
        arithmetic and without the list of every solution (for single calls in a loop). A
        target out of reach or outside the limits raises as `ik` does."""
        if isinstance(p_BT, np.ndarray):  # Python floats: numpy scalars are slower in arithmetic
            p_BT = p_BT.tolist()
        if isinstance(q_near, np.ndarray):
            q_near = q_near.tolist()
        X, Y, Z = p_BT
        n0, n1, n2, n3 = q_near
        phi = float(phi)
        lo0, lo1, lo2, lo3 = self._lo
        hi0, hi1, hi2, hi3 = self._hi
        pi, two_pi = math.pi, _TWO_PI
        best, best_d = None, math.inf
        for q1, ok, _, elbows in closed_form(_SCALAR, self._ik_consts, X, Y, Z, phi, float(n0)):
            if not ok:
                continue
            q1 = (q1 + pi) % two_pi - pi
            if not lo0 <= q1 <= hi0:
                q1 = q1 + two_pi if lo0 <= q1 + two_pi <= hi0 else q1 - two_pi
                if not lo0 <= q1 <= hi0:
                    continue
            for q2, q3 in elbows:
                if not lo2 <= q3 <= hi2:
                    continue
                q2 = (q2 + pi) % two_pi - pi
                if not lo1 <= q2 <= hi1:
                    q2 = q2 + two_pi if lo1 <= q2 + two_pi <= hi1 else q2 - two_pi
                    if not lo1 <= q2 <= hi1:
                        continue
                q4 = (phi - q2 - q3 + pi) % two_pi - pi
                if not lo3 <= q4 <= hi3:
                    q4 = q4 + two_pi if lo3 <= q4 + two_pi <= hi3 else q4 - two_pi
                    if not lo3 <= q4 <= hi3:
                        continue
                d = (q1 - n0) ** 2 + (q2 - n1) ** 2 + (q3 - n2) ** 2 + (q4 - n3) ** 2
                if d < best_d:
                    best, best_d = (q1, q2, q3, q4), d
        if best is None:  # out of reach, or outside the limits: ik says which and by how much
            found = self.ik(p_BT, phi, q_near).q
            raise RuntimeError(f"ik_nearest found nothing where ik found {found} for {p_BT}, {phi}")
        return best

    def ik_free_pitch(
        self,
        p_BT: np.ndarray,
        phi_range: tuple[float, float] = (-math.pi / 2, math.pi / 2),
        samples: int = 361,
    ) -> IKResult:
        """The pitch in `phi_range` (rad) and branch with the largest joint-limit margin."""
        p = _finite("p_BT", p_BT, (3,)).reshape(3)
        lo, hi = (float(x) for x in _finite("phi_range", phi_range, (2,)))
        if lo > hi:
            raise InvalidInputError("phi_range", phi_range, "must be (low, high) with low <= high")
        phis = np.linspace(lo, hi, max(2, samples))

        def margins(ph: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
            q, real, within, miss = self.ik_batch(np.broadcast_to(p, (ph.size, 3)), ph)
            m = np.where(within, self.limits.margin(np.nan_to_num(q)), -np.inf)
            return m, real, miss.min(axis=-1)

        m, real, miss = margins(phis)
        if not real.any():
            raise UnreachableError(p, phis[np.argmin(miss)], float(miss.min()))
        if not np.isfinite(m).any():
            solutions = self.ik_all(p, phis[np.argmax(real.any(axis=1))])
            excess = min(-float(self.limits.margin(s.q)) for s in solutions)
            raise OutsideJointLimitsError(p, phis[0], solutions, excess)
        i, b = np.unravel_index(np.argmax(m), m.shape)
        # Golden-section refinement of the margin on the neighbouring grid cells.
        a_, c_ = phis[max(i - 1, 0)], phis[min(i + 1, len(phis) - 1)]
        g = (math.sqrt(5.0) - 1.0) / 2.0
        for _ in range(40):
            x1, x2 = c_ - g * (c_ - a_), a_ + g * (c_ - a_)
            mm, _, _ = margins(np.array([x1, x2]))
            if mm[0, b] >= mm[1, b]:
                c_ = x2
            else:
                a_ = x1
        phi_best = 0.5 * (a_ + c_)
        mm, _, _ = margins(np.array([phi_best]))
        if mm[0, b] < m[i, b]:
            phi_best = float(phis[i])
        solutions = self.ik_all(p, phi_best)
        chosen = next(s for s in solutions if s.branch == BRANCHES[b])
        return IKResult(chosen.q.copy(), float(phi_best), solutions, chosen.branch)
