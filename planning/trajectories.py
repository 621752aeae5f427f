"""Time-optimal parameterisation of joint paths with toppra, within servo limits.

A path is q(s) (rad) over a path parameter s (unitless for joint moves, m along a line);
toppra finds the fastest s(t) that starts and ends at rest subject to joint velocity
(rad/s), acceleration (rad/s^2) and torque (N m, from Drake's inverse dynamics) limits,
and optionally a cap on the tool's speed (m/s).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import toppra
import toppra.algorithm as ta_algo
import toppra.constraint as ta_constraint
from toppra._CythonUtils import _create_velocity_constraint_varying
from toppra.algorithm.algorithm import ParameterizationAlgorithm
from toppra.constants import MAX_TRIES, SMALL, TINY
from toppra.constraint import canlinear_colloc_to_interpolate
from toppra.solverwrapper.cy_seidel_solverwrapper import seidelWrapper

from pegbot.planning.exceptions import InfeasiblePlanError

# joint torques (N, dof) N m for states q, qd, qdd (each (N, dof): rad, rad/s, rad/s^2)
InverseDynamics = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


class BatchedTorqueConstraint(ta_constraint.LinearConstraint):
    """toppra's joint torque constraint |tau| <= tau_lim (N m), its coefficients along the
    grid (tau = a(s) s_dd + b(s) s_d^2 + c(s)) from one batched inverse-dynamics call over
    every grid point, three states each, instead of three calls per point."""

    def __init__(self, inv_dyn_along: InverseDynamics, tau_lim: np.ndarray):
        super().__init__()
        self.inv_dyn_along = inv_dyn_along
        self.tau_lim = np.array(tau_lim, dtype=float)
        self.dof = self.tau_lim.shape[0]
        self.identical = True
        self._format_string = f"    Torque limit (N m): {self.tau_lim.tolist()}\n"
        self._F = np.vstack([np.eye(self.dof), -np.eye(self.dof)])
        self._g = np.concatenate([self.tau_lim[:, 1], -self.tau_lim[:, 0]])

    def compute_constraint_params(self, path, gridpoints):
        if path.dof != self.get_dof():
            raise ValueError(f"constraint dof ({self.get_dof()}) differs from the path's ({path.dof})")
        p, ps, pss = path.eval(gridpoints), path.evald(gridpoints), path.evaldd(gridpoints)
        zero, n = np.zeros_like(p), len(p)
        # c = tau(q, 0, 0), a = tau(q, 0, q') - c, b = tau(q, q', q'') - c: one call of 3N states
        tau = self.inv_dyn_along(
            np.vstack([p, p, p]), np.vstack([zero, zero, ps]), np.vstack([zero, ps, pss])
        )
        c = tau[:n]
        a, b = tau[n : 2 * n] - c, tau[2 * n :] - c
        F, g = self._F, self._g
        if self.discretization_type == ta_constraint.DiscretizationType.Collocation:
            return a, b, c, F, g, None, None
        return canlinear_colloc_to_interpolate(a, b, c, F, g, None, None, gridpoints, identical=True)


class ToolSpeedConstraint(ta_constraint.LinearConstraint):
    """A cap on the tool's speed as a path-velocity bound, evaluated along the whole grid
    at once: |qd_j| <= min(v_j, cap(s) |q'_j(s)| / speed_factor(s)) for joint speed limits
    v_j (rad/s), cap (m/s, inf for none) and speed_factor = |dp_T/ds| (m per unit s), both
    functions of the grid (N,) -> (N,)."""

    def __init__(self, v_max: np.ndarray, speed_factor, cap):
        super().__init__()
        self.v_max = np.asarray(v_max, dtype=float)
        self.dof = self.v_max.shape[0]
        self.speed_factor, self.cap = speed_factor, cap
        self._format_string = "    Tool speed cap\n"

    def compute_constraint_params(self, path, gridpoints):
        gridpoints = np.asarray(gridpoints, dtype=float)
        qs = path(gridpoints, 1)
        cap = np.asarray(self.cap(gridpoints), dtype=float)
        capped = np.isfinite(cap)
        f = np.maximum(np.asarray(self.speed_factor(gridpoints), dtype=float), 1e-12)
        speed = np.where(capped, cap, 0.0)[:, None] * np.abs(qs) / f[:, None] + 1e-12
        bound = np.where(capped[:, None], np.minimum(self.v_max, speed), self.v_max)
        _, _, xbound_ = _create_velocity_constraint_varying(qs, np.stack([-bound, bound], axis=2))
        xbound = np.array(xbound_)
        xbound[:, 0] = xbound_[:, 1]
        xbound[:, 1] = -xbound_[:, 0]
        return None, None, None, None, None, None, xbound


@functools.lru_cache(maxsize=16)
def _kinematic_constraints(velocity: bytes, acceleration: bytes) -> tuple:
    """toppra's joint velocity and acceleration constraints for bounds (dof, 2) given as
    float64 bytes (built once per limits: their constructors format strings)."""
    vlim, alim = (np.frombuffer(b, dtype=float).reshape(-1, 2) for b in (velocity, acceleration))
    return (
        ta_constraint.JointVelocityConstraint(vlim),
        ta_constraint.JointAccelerationConstraint(alim),
    )


@dataclass(frozen=True)
class Limits:
    """Per-joint limits a plan must respect: velocity (rad/s), acceleration (rad/s^2),
    torque (N m). `scale` (0, 1] shrinks them while planning so that the collocation
    between grid points stays inside the true limits."""

    velocity: np.ndarray
    acceleration: np.ndarray
    torque: np.ndarray
    scale: float = 0.98


class PhaseTrajectory:
    """q(t) of one phase (t from 0 to `duration` s), with derivatives."""

    def __init__(self, duration: float, fn: Callable[[np.ndarray, int], np.ndarray]):
        self.duration = float(duration)
        self._fn = fn

    def __call__(self, t: np.ndarray | float, order: int = 0) -> np.ndarray:
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        return self._fn(t, order)

    def states(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q (rad), qd (rad/s) and qdd (rad/s^2) at times t (s), each t.shape + (dof,)."""
        return self(t, 0), self(t, 1), self(t, 2)

    def reversed(self) -> PhaseTrajectory:
        """This motion played backwards: q(T - t), its velocity negated."""
        return _Reversed(self)

    @classmethod
    def hold(cls, q: np.ndarray, duration: float) -> PhaseTrajectory:
        q = np.asarray(q, dtype=float)

        def fn(t, order):
            out = np.broadcast_to(q if order == 0 else np.zeros_like(q), np.shape(t) + q.shape)
            return np.array(out)

        return cls(duration, fn)


class _Reversed(PhaseTrajectory):
    def __init__(self, forward: PhaseTrajectory):
        self.forward = forward
        super().__init__(
            forward.duration, lambda t, order: (-1.0) ** order * forward(forward.duration - t, order)
        )

    def states(self, t):
        q, qd, qdd = self.forward.states(
            self.duration - np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        )
        return q, -qd, qdd


class TimedPath(PhaseTrajectory):
    """A path q(s) timed by a path-velocity profile with constant path acceleration between
    grid points (toppra's `ParametrizeConstAccel`, evaluated for all times at once):
    grid `ss` (path units), ds/dt `vs` at the grid points (path units per s)."""

    def __init__(self, path: toppra.SplineInterpolator, ss: np.ndarray, vs: np.ndarray):
        self.path = path
        self._ss = np.asarray(ss, dtype=float)
        self._vs = np.asarray(vs, dtype=float)
        self._ts = grid_times(self._ss, self._vs)
        self._us = 0.5 * np.diff(self._vs**2) / np.diff(self._ss)
        super().__init__(self._ts[-1], self._evaluate)

    def timing(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """s, ds/dt (1/s) and d2s/dt2 (1/s^2) at times t (s, clipped to the phase)."""
        t = np.clip(np.asarray(t, dtype=float), 0.0, self.duration)
        i = np.minimum(np.searchsorted(self._ts, t, side="right") - 1, len(self._us) - 1)
        dt, u, v0 = t - self._ts[i], self._us[i], self._vs[i]
        return self._ss[i] + dt * v0 + 0.5 * dt**2 * u, v0 + dt * u, u

    def _evaluate(self, t: np.ndarray, order: int) -> np.ndarray:
        s, sd, sdd = self.timing(t)
        if order == 0:
            return self._at(s, 0)
        if order == 1:
            return self._at(s, 1) * sd[..., None]
        if order == 2:
            return self._at(s, 2) * (sd**2)[..., None] + self._at(s, 1) * sdd[..., None]
        raise ValueError(f"order {order} is not one of 0, 1, 2")

    def _at(self, s: np.ndarray, order: int) -> np.ndarray:
        return self.path(s.ravel(), order).reshape(s.shape + (self.path.dof,))

    def states(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, sd, sdd = self.timing(t)
        q, qs, qss = self._at(s, 0), self._at(s, 1), self._at(s, 2)
        return q, qs * sd[..., None], qss * (sd**2)[..., None] + qs * sdd[..., None]


class SeidelTOPPRA(ta_algo.TOPPRA):
    """toppra's TOPPRA with its seidel solver, its backward (controllable sets) and forward
    passes written without per-stage allocations: the same solver calls with the same
    arguments as toppra's own loops (identical profiles), in a third of their time. Skips
    toppra's probe for optional solvers at every instance (importlib lookups)."""

    def __init__(self, constraints, path, gridpoints: np.ndarray):
        ParameterizationAlgorithm.__init__(self, constraints, path, gridpoints=gridpoints)
        self.solver_wrapper = seidelWrapper(self.constraints, self.path, self.gridpoints, solve_lp1d=True)

    def compute_controllable_sets(self, sdmin: float, sdmax: float) -> np.ndarray:
        """(N+1, 2) squared path velocities controllable to [sdmin, sdmax] at the end; from
        the first stage that fails on, NaN."""
        sw, N = self.solver_wrapper, self._N
        K = np.full((N + 1, 2), np.nan)
        lo, hi = K[N] = sdmin**2, sdmax**2
        g_up = np.zeros(sw.get_no_vars())
        g_up[:2] = 1e-9, -1.0
        g_down = -g_up
        solve, nan = sw.solve_stagewise_optim, np.nan
        sw.setup_solver()
        for i in range(N - 1, -1, -1):
            hi, lo = solve(i, None, g_up, nan, nan, lo, hi)[1], solve(i, None, g_down, nan, nan, lo, hi)[1]
            lo = max(lo, 0.0)  # NaN stays NaN
            K[i] = lo, hi
            if hi != hi or lo != lo:
                return K
        sw.close_solver()
        return K

    def compute_parameterization(self, sd_start: float, sd_end: float, return_data: bool = False):
        """toppra's ReachabilityAlgorithm.compute_parameterization (same retries on a
        slightly infeasible forward step, same returns: path accelerations (N,), velocities
        (N+1,), auxiliary variables (N, 0), and with `return_data` the controllable sets)."""
        if sd_end < 0 or sd_start < 0:
            raise toppra.exceptions.BadInputVelocities(f"negative path velocities: ({sd_start}, {sd_end})")
        data = self._problem_data
        K = self.compute_controllable_sets(sd_end, sd_end)
        x_start = sd_start**2
        if np.isnan(K).any() or x_start + SMALL < K[0, 0] or K[0, 1] + SMALL < x_start:
            data.return_code = ta_algo.ParameterizationReturnCode.FailUncontrollable
            return (None, None, None, K) if return_data else (None, None, None)
        data.K = K
        sw, N = self.solver_wrapper, self._N
        deltas = sw.get_deltas()
        xs, us = np.zeros(N + 1), np.zeros(N)
        xs[0] = x_start
        g = np.zeros(sw.get_no_vars())
        g[1] = -1.0
        solve = sw.solve_stagewise_optim
        sw.setup_solver()
        i = tries = 0
        while i < N:
            g[0] = -2 * deltas[i]
            x = xs[i]
            u = solve(i, None, g, x, x, K[i + 1, 0], K[i + 1, 1])[0]
            if u != u:  # slightly infeasible: lower the velocity a little and try again
                if tries < MAX_TRIES:
                    xs[i] = max(x - TINY, 0.999 * x)
                    tries += 1
                    continue
                xs[i + 1 :] = np.nan
                break
            tries = 0
            us[i] = u
            x_next = x + 2 * deltas[i] * u
            x_next = max(x_next - TINY, 0.9999 * x_next)
            xs[i + 1] = min(K[i + 1, 1], max(K[i + 1, 0], x_next))
            i += 1
        sw.close_solver()
        data.sd_vec, data.sdd_vec = np.sqrt(xs), us
        ok = not np.isnan(data.sd_vec).any()
        data.return_code = (
            ta_algo.ParameterizationReturnCode.Ok if ok else ta_algo.ParameterizationReturnCode.ErrUnknown
        )
        v = np.zeros((N, sw.get_no_vars() - 2))
        return (us, data.sd_vec, v, K) if return_data else (us, data.sd_vec, v)


def spline_path(s: np.ndarray, q: np.ndarray) -> toppra.SplineInterpolator:
    """A C2 cubic spline q(s) through samples (s (N,), q (N, 4))."""
    return toppra.SplineInterpolator(np.asarray(s, dtype=float), np.asarray(q, dtype=float))


def time_parameterize(
    path: toppra.SplineInterpolator,
    limits: Limits,
    inv_dyn: InverseDynamics | None,
    *,
    tool_speed: tuple[Callable[[np.ndarray], np.ndarray], Callable[[np.ndarray], np.ndarray]] | None = None,
    gridpoints: int | np.ndarray = 100,
    phase: str = "",
    joint_names: tuple[str, ...] = (),
) -> PhaseTrajectory:
    """Fastest rest-to-rest timing of `path` (toppra, constant acceleration between grid points).

    Args:
        tool_speed: (speed_factor, cap), functions of the grid s (N,) -> (N,):
            speed_factor(s) = |dp_T/ds| (m per unit s) and cap(s), the cap on the tool's
            speed (m/s, inf for none) at s; enforced as a path-velocity bound.
        gridpoints: number of uniform grid points, or the grid itself.
        joint_names: names for the error messages (default: "joint 1".."joint N").
    Raises:
        InfeasiblePlanError naming the limit, where it fails (time into the phase) and by
        how much.
    """
    s0, s1 = path.path_interval
    grid = np.linspace(s0, s1, gridpoints) if np.isscalar(gridpoints) else np.asarray(gridpoints)
    k = limits.scale
    vlim = np.stack([-k * limits.velocity, k * limits.velocity], axis=1)
    alim = np.stack([-k * limits.acceleration, k * limits.acceleration], axis=1)
    constraints = list(_kinematic_constraints(vlim.tobytes(), alim.tobytes()))
    if tool_speed is not None:
        factor, cap = tool_speed
        constraints.append(ToolSpeedConstraint(k * limits.velocity, factor, lambda s: k * cap(s)))
    if inv_dyn is not None:
        taulim = np.stack([-k * limits.torque, k * limits.torque], axis=1)
        constraints.append(BatchedTorqueConstraint(inv_dyn, taulim))
    instance = SeidelTOPPRA(constraints, path, grid)
    instance.compute_parameterization(0.0, 0.0)
    data = instance.problem_data
    if data.return_code != ta_algo.ParameterizationReturnCode.Ok:
        raise _diagnose(path, grid, limits, inv_dyn, constraints[:2], phase, joint_names)
    return TimedPath(path, data.gridpoints, data.sd_vec)


def grid_times(grid: np.ndarray, sd: np.ndarray) -> np.ndarray:
    """Time (s) at each grid point of toppra's path-velocity profile `sd` (ds/dt at the grid
    points), with constant acceleration between them: dt = 2 ds / (sd_i + sd_i+1)."""
    ds = np.diff(np.asarray(grid, dtype=float))
    v = np.asarray(sd, dtype=float)
    return np.concatenate([[0.0], np.cumsum(2.0 * ds / np.maximum(v[:-1] + v[1:], 1e-12))])


def _diagnose(path, grid, limits, inv_dyn, kinematic_constraints, phase, joint_names) -> InfeasiblePlanError:
    """Find why toppra found no timing: a static torque beyond the limit, at the time a
    plan without the torque limit would reach it."""
    q = path(grid)
    names = joint_names or tuple(f"joint {j + 1}" for j in range(path.dof))
    inst = SeidelTOPPRA(kinematic_constraints, path, grid)
    inst.compute_parameterization(0.0, 0.0)
    data = inst.problem_data
    t_at = (
        grid_times(data.gridpoints, data.sd_vec)
        if data.return_code == ta_algo.ParameterizationReturnCode.Ok
        else np.full(len(grid), np.nan)
    )
    if inv_dyn is not None:
        tau_g = inv_dyn(q, np.zeros_like(q), np.zeros_like(q))
        excess = np.abs(tau_g) - limits.torque
        i, j = np.unravel_index(np.argmax(excess), excess.shape)
        if excess[i, j] > 0:
            t = None if np.isnan(t_at[i]) else float(t_at[i])
            return InfeasiblePlanError(
                f"phase '{phase}': holding the arm needs {abs(tau_g[i, j]):.3f} N m at the {names[j]} "
                f"joint, {excess[i, j]:.3f} N m over its {limits.torque[j]:.3f} N m limit"
                + (f" (at t = {t:.3f} s into the phase)" if t is not None else "")
                + "; raise the supply voltage, lighten the arm or move the target closer",
                constraint="torque",
                phase=phase,
                t=t,
                excess=float(excess[i, j]),
                joint=names[j],
            )
    return InfeasiblePlanError(
        f"phase '{phase}': no timing satisfies the velocity, acceleration and torque limits together "
        "(toppra found the path uncontrollable); lower the load or raise the limits",
        constraint="torque" if inv_dyn is not None else "acceleration",
        phase=phase,
    )
