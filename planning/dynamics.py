"""Inverse dynamics of the arm from Drake's MultibodyPlant, and servo torque checks.

Torques in N m, angles in rad, rates in rad/s and rad/s^2. Gravity acts along -z of the
arm's base frame B (the car stands on level ground).
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.tree import MultibodyForces

from pegbot.models import RobotParams
from pegbot.models.plant import build_arm_plant
from pegbot.planning.rnea import SerialChain

GRAVITY_M_S2 = 9.81
CHAIN_CHECK_TOL_NM = 1e-9  # the batched chain must agree with Drake this well, else Drake is used


class ArmDynamics:
    """Inverse dynamics tau = M(q) qdd + C(q, qd) qd - tau_g(q) of the four arm joints."""

    def __init__(self, params: RobotParams, urdf: str | None = None):
        self.params = params
        arm = build_arm_plant(params, urdf=urdf)
        self.plant = arm.plant
        self.plant.mutable_gravity_field().set_gravity_vector([0.0, 0.0, -GRAVITY_M_S2])
        self._context = self.plant.CreateDefaultContext()
        self._forces = MultibodyForces(self.plant)
        self._idx = arm.joint_position_indices()
        if not np.array_equal(self._idx, np.arange(4)) or self.plant.num_velocities() != 4:
            raise RuntimeError(f"expected a 4-joint arm plant, got position indices {self._idx}")
        self.chain = self._checked_chain(params)
        self.time_reversible = self._time_reversible()

    def _checked_chain(self, params: RobotParams) -> SerialChain | None:
        """The batched recursive Newton-Euler chain of this plant, if it reproduces Drake's
        inverse dynamics on a few seeded states (a plant with damping, rotor inertia or
        another shape falls back to Drake, point by point)."""
        try:
            chain = SerialChain.from_plant(self.plant, list(params.joint_names))
        except ValueError:
            return None
        rng = np.random.default_rng(0)
        x = rng.uniform(-2.0, 2.0, (3, 8, 4)) * np.array([1.0, 5.0, 20.0])[:, None, None]
        ref = np.array([self.inverse_dynamics(a, b, c) for a, b, c in zip(*x, strict=True)])
        if np.max(np.abs(chain.inverse_dynamics(*x) - ref)) > CHAIN_CHECK_TOL_NM:
            return None
        return chain

    def _time_reversible(self) -> bool:
        """Whether tau(q, qd, qdd) = tau(q, -qd, qdd) on a few seeded states: no damping or
        other velocity-odd force, so a motion played backwards needs the same torques at
        the same instants (a time-optimal timing of a path, reversed, is that of the path
        reversed)."""
        rng = np.random.default_rng(1)
        q, qd, qdd = rng.uniform(-2.0, 2.0, (3, 8, 4)) * np.array([1.0, 5.0, 20.0])[:, None, None]
        tau, tau_back = self.inverse_dynamics_along(q, qd, qdd), self.inverse_dynamics_along(q, -qd, qdd)
        return bool(np.max(np.abs(tau - tau_back)) <= CHAIN_CHECK_TOL_NM)

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """Joint torques (N m) for one state (q rad, qd rad/s) and acceleration (rad/s^2)."""
        ctx = self._context
        self.plant.SetPositions(ctx, np.asarray(q, dtype=float))
        self.plant.SetVelocities(ctx, np.asarray(qd, dtype=float))
        self.plant.CalcForceElementsContribution(ctx, self._forces)
        return self.plant.CalcInverseDynamics(ctx, np.asarray(qdd, dtype=float), self._forces)

    def inverse_dynamics_along(self, q, qd, qdd) -> np.ndarray:
        """Torques (N, 4) N m along a sampled trajectory (each argument (N, 4)), all at once
        (the batched chain; Drake point by point when the chain is not this plant's)."""
        q, qd, qdd = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, qd, qdd))
        if self.chain is not None:
            return self.chain.inverse_dynamics(q, qd, qdd)
        return np.array([self.inverse_dynamics(a, b, c) for a, b, c in zip(q, qd, qdd, strict=True)])

    def linearised(self, q, step_rad: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """At joints q (4,) rad, from Drake point by point (a handful of calls beats one
        batched chain call this small): the inertia M(q) (4, 4) kg m^2, the holding torque
        (4,) N m and its gradient (4, 4) N m/rad by a forward difference of `step_rad` rad."""
        q = np.asarray(q, dtype=float)
        self.plant.SetPositions(self._context, q)
        M = self.plant.CalcMassMatrix(self._context)
        z = np.zeros(4)
        hold = self.inverse_dynamics(q, z, z)
        moved = [self.inverse_dynamics(q + step_rad * e, z, z) for e in np.eye(4)]
        return M, hold, (np.column_stack(moved) - hold[:, None]) / step_rad

    def gravity_torque(self, q) -> np.ndarray:
        """Static torques (N m) that hold the arm still at q."""
        return self.inverse_dynamics(q, np.zeros(4), np.zeros(4))

    def torque_limits(self, voltage_v: float | None = None) -> np.ndarray:
        """Per-joint torque a plan may use (N m) at the supply voltage (V)."""
        if voltage_v is None:
            return self.params.torque_limits()
        return np.minimum(self.params.servo.torque_limit(voltage_v), self.params.limits.effort)
