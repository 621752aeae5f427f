"""Drake's numerical inverse kinematics on the arm's own URDF: the general solver for a
serial arm the closed form (`planning.kinematics`) does not fit, and its check where it
does. The target is the tool point T (E moved to p_ET) at p_BT and the tool's axis (E's
x) along d_B, both in the arm's base frame B. Angles in rad, lengths in m."""

from __future__ import annotations

import numpy as np
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import Solve

from pegbot.models import RobotParams
from pegbot.models.plant import build_arm_plant
from pegbot.planning.exceptions import InvalidInputError, NumericalIKError

POSITION_TOL_M = 1e-10  # the position constraints' half-width (m)
POSITION_MISS_M = 1e-9  # a solution's tool point is at most this far from the target (m)
AXIS_LEVER_M = 0.1  # the tool's axis is held by a second point this far behind T (m)
AXIS_TOL_RAD = 1e-9  # the largest angle (rad) between the tool's axis and the one asked
POLISH_STEPS = 6  # Gauss-Newton steps after the solver (each about squares the miss)
# starts tried: q_near (or the limits' middle), then seeded random ones (from far starts the
# solver can stall on a joint limit: 8 missed 3 of 300 of the tracked arm's poses, 32 none;
# on the SO-101, 32 missed 1 of 1000 and 64 missed 3 of 1000, each with the elbow and the
# wrist near their upper limits; 128 none of 3000). Most poses take the first.
STARTS = 128


class NumericalIK:
    """`solve(p_BT, d_B, q_near)`: joint angles (rad, in `params.joint_names`' order)
    within the URDF's limits that put the tool point at p_BT and its axis along d_B: the
    solution nearest q_near that a solve from q_near reaches, else the first a seeded
    random start reaches (SNOPT or IPOPT, as Drake picks; each polished to 1e-9 m)."""

    def __init__(self, params: RobotParams, starts: int = STARTS, seed: int = 0):
        self.params = params
        self.arm = build_arm_plant(params)
        plant = self.arm.plant
        self.context = plant.CreateDefaultContext()
        self._index = np.array(
            [plant.GetJointByName(n, self.arm.arm).position_start() for n in params.joint_names]
        )
        self._lower = plant.GetPositionLowerLimits()
        self._upper = plant.GetPositionUpperLimits()
        self._p_ET = np.array([params.tool.p_ET[0], params.tool.p_ET[1], 0.0])
        self.starts = max(1, int(starts))
        self.seed = seed

    def _positions(self, q: np.ndarray) -> np.ndarray:
        full = np.clip(np.zeros(self.arm.plant.num_positions()), self._lower, self._upper)
        full[self._index] = q
        return full

    def tool_pose(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(p_BT, the tool's axis in B) at joint angles q (rad), through Drake's FK."""
        plant = self.arm.plant
        plant.SetPositions(self.context, self._positions(np.asarray(q, dtype=float)))
        X_BE = plant.CalcRelativeTransform(self.context, self.arm.frame_B, self.arm.frame_E)
        return X_BE.multiply(self._p_ET), X_BE.rotation().matrix()[:, 0]

    def solve(self, p_BT, d_B, q_near=None) -> np.ndarray:
        """The joint angles (rad); NumericalIKError when no start reaches the target."""
        p_BT = np.asarray(p_BT, dtype=float)
        d_B = np.asarray(d_B, dtype=float)
        for name, v in (("p_BT", p_BT), ("d_B", d_B)):
            if v.shape != (3,) or not np.all(np.isfinite(v)):
                raise InvalidInputError(name, v, "must be 3 finite numbers")
        if np.linalg.norm(d_B) < 1e-9:
            raise InvalidInputError("d_B", d_B, "must not be zero")
        d_B = d_B / np.linalg.norm(d_B)
        lo, hi = self._lower[self._index], self._upper[self._index]
        near = 0.5 * (lo + hi) if q_near is None else np.clip(np.asarray(q_near, dtype=float), lo, hi)
        rng = np.random.default_rng(self.seed)
        best = (np.inf, np.inf)
        for k in range(self.starts):
            start = near if k == 0 else rng.uniform(lo, hi)
            q = self._solve_from(p_BT, d_B, near, start)
            p, axis = self.tool_pose(q)
            miss = float(np.linalg.norm(p - p_BT))
            angle = float(np.arctan2(np.linalg.norm(np.cross(axis, d_B)), axis @ d_B))  # arccos loses 1e-8
            best = min(best, (miss, angle))
            if miss <= POSITION_MISS_M and angle <= AXIS_TOL_RAD:
                return q
        raise NumericalIKError(p_BT, d_B, self.starts, *best)

    def _solve_from(self, p_BT, d_B, near, start) -> np.ndarray:
        """One solve from `start` (rad), its cost the squared distance to `near` (rad)."""
        plant, arm = self.arm.plant, self.arm
        ik = InverseKinematics(plant, with_joint_limits=True)
        ik.AddPositionConstraint(
            arm.frame_E, self._p_ET, arm.frame_B, p_BT - POSITION_TOL_M, p_BT + POSITION_TOL_M
        )
        # the axis as a second point AXIS_LEVER_M behind the tool point (an angle constraint
        # near zero is ill-conditioned: arccos's slope is infinite there)
        p_BA = p_BT - AXIS_LEVER_M * d_B
        p_EA = self._p_ET - np.array([AXIS_LEVER_M, 0.0, 0.0])
        ik.AddPositionConstraint(arm.frame_E, p_EA, arm.frame_B, p_BA - POSITION_TOL_M, p_BA + POSITION_TOL_M)
        q_vars = ik.q()[self._index]
        ik.prog().AddQuadraticErrorCost(np.eye(len(self._index)), near, q_vars)
        result = Solve(ik.prog(), self._positions(start))
        # polished even where the solver gave up near a limit: the check in `solve` decides
        return self._polished(np.asarray(result.GetSolution(ik.q()))[self._index], p_BT, p_BA, p_EA)

    def _polished(self, q: np.ndarray, p_BT, p_BA, p_EA) -> np.ndarray:
        """q (rad) after POLISH_STEPS Gauss-Newton steps on the two points' misses (the
        solver stops at its own feasibility tolerance, some 1e-6 m), within the limits."""
        from pydrake.multibody.tree import JacobianWrtVariable

        plant, arm = self.arm.plant, self.arm
        lo, hi = self._lower[self._index], self._upper[self._index]
        points = np.stack([self._p_ET, p_EA], axis=1)
        want = np.concatenate([p_BT, p_BA])
        for _ in range(POLISH_STEPS):
            plant.SetPositions(self.context, self._positions(q))
            X_BE = plant.CalcRelativeTransform(self.context, arm.frame_B, arm.frame_E)
            miss = np.concatenate([X_BE.multiply(points[:, 0]), X_BE.multiply(points[:, 1])]) - want
            if np.max(np.abs(miss)) < 1e-13:
                break
            J = plant.CalcJacobianTranslationalVelocity(
                self.context, JacobianWrtVariable.kQDot, arm.frame_E, points, arm.frame_B, arm.frame_B
            )[:, self._index]
            q = np.clip(q - np.linalg.lstsq(J, miss, rcond=None)[0], lo, hi)
        return q
