"""Times on toppra's grid from its own path-velocity profile; the vectorised evaluation and
constraints against toppra's own."""

import numpy as np
import pytest
import toppra.algorithm as ta_algo
import toppra.constraint as ta_constraint

from pegbot.planning.trajectories import SeidelTOPPRA, TimedPath, ToolSpeedConstraint, grid_times, spline_path

TIME_TOL_S = 1e-6
Q_TOL_RAD = 1e-6


def test_grid_times_are_where_the_trajectory_passes_each_grid_point():
    s = np.linspace(0.0, 1.0, 6)
    q = np.stack([np.sin(2 * s), s**2, -s, 0.5 * np.cos(3 * s)], axis=1)
    path = spline_path(s, q)
    grid = np.linspace(0.0, 1.0, 60) ** 1.5  # uneven, as the planners' grids are
    lim = np.stack([-np.full(4, 2.0), np.full(4, 2.0)], axis=1)
    inst = ta_algo.TOPPRA(
        [ta_constraint.JointVelocityConstraint(lim), ta_constraint.JointAccelerationConstraint(3 * lim)],
        path,
        gridpoints=grid,
        parametrizer="ParametrizeConstAccel",
    )
    traj = inst.compute_trajectory(0.0, 0.0)
    t = grid_times(inst.problem_data.gridpoints, inst.problem_data.sd_vec)
    assert abs(t[-1] - traj.duration) < TIME_TOL_S
    np.testing.assert_allclose(traj(t), path(grid), atol=Q_TOL_RAD)
    # the uniform index-to-time map it replaces is off by far more than that
    assert np.max(np.abs(np.linspace(0, traj.duration, len(grid)) - t)) > 100 * TIME_TOL_S


EVAL_TOL = 1e-12  # same arithmetic as toppra's parametrizer, vectorised


def _toppra_instance(path, grid, constraints):
    return ta_algo.TOPPRA(constraints, path, gridpoints=grid, parametrizer="ParametrizeConstAccel")


def test_timed_path_evaluates_as_toppra_parametrizer():
    rng = np.random.default_rng(3)
    s = np.linspace(0.0, 1.0, 6)
    path = spline_path(s, np.stack([np.sin(2 * s), s**2, -s, 0.5 * np.cos(3 * s)], axis=1))
    grid = np.linspace(0.0, 1.0, 50) ** 1.3
    lim = np.stack([-np.full(4, 1.5), np.full(4, 1.5)], axis=1)
    inst = _toppra_instance(
        path,
        grid,
        [ta_constraint.JointVelocityConstraint(lim), ta_constraint.JointAccelerationConstraint(4 * lim)],
    )
    ref = inst.compute_trajectory(0.0, 0.0)
    ours = TimedPath(path, inst.problem_data.gridpoints, inst.problem_data.sd_vec)
    assert ours.duration == pytest.approx(ref.duration, abs=EVAL_TOL)
    t = np.concatenate([[0.0, ours.duration], rng.uniform(0.0, ours.duration, 300)])
    states = ours.states(t)
    for order in range(3):
        np.testing.assert_allclose(ours(t, order), ref(t, order), atol=EVAL_TOL)
        np.testing.assert_allclose(states[order], ref(t, order), atol=EVAL_TOL)
    # a (2, 3) block of times keeps its shape
    assert ours(t[:6].reshape(2, 3), 1).shape == (2, 3, 4)


def test_tool_speed_constraint_matches_toppra_per_point_constraint():
    s = np.linspace(0.0, 0.1, 5)
    path = spline_path(s, np.stack([s, 2 * s**2, -3 * s, np.sin(10 * s)], axis=1))
    grid = np.linspace(0.0, 0.1, 40)
    v = np.array([1.0, 2.0, 1.5, 3.0])

    def cap(x):
        return np.where((x > 0.03) & (x < 0.07), 0.02, np.inf)

    def vlim_func(x):
        c = float(cap(np.array([x]))[0])
        if not np.isfinite(c):
            return np.stack([-v, v], axis=1)
        bound = np.minimum(v, c * np.abs(path(x, 1)) + 1e-12)
        return np.stack([-bound, bound], axis=1)

    ours = ToolSpeedConstraint(v, np.ones_like, cap).compute_constraint_params(path, grid)[-1]
    ref = ta_constraint.JointVelocityConstraintVarying(vlim_func).compute_constraint_params(path, grid)[-1]
    np.testing.assert_array_equal(ours, ref)
    assert np.all(ours[(grid > 0.03) & (grid < 0.07), 1] <= 0.02**2 * (1 + 1e-9))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_seidel_toppra_profiles_equal_toppras_own(seed):
    rng = np.random.default_rng(seed)
    s = np.linspace(0.0, 1.0, 7)
    path = spline_path(s, np.cumsum(rng.normal(0.0, 0.4, (7, 4)), axis=0))
    grid = np.sort(np.concatenate([[0.0, 1.0], rng.uniform(0.0, 1.0, 80)]))
    lim = np.stack([-np.full(4, 1.0), np.full(4, 1.0)], axis=1) * rng.uniform(0.5, 2.0, (4, 1))
    constraints = [
        ta_constraint.JointVelocityConstraint(lim),
        ta_constraint.JointAccelerationConstraint(3 * lim),
        ToolSpeedConstraint(np.full(4, 1.2), lambda x: np.full_like(x, 2.0), lambda x: np.full_like(x, 0.3)),
    ]
    ref = ta_algo.TOPPRA(constraints, path, gridpoints=grid, solver_wrapper="seidel")
    ref.compute_parameterization(0.0, 0.0)
    ours = SeidelTOPPRA(constraints, path, grid)
    ours.compute_parameterization(0.0, 0.0)
    assert (
        ours.problem_data.return_code == ref.problem_data.return_code == ta_algo.ParameterizationReturnCode.Ok
    )
    np.testing.assert_array_equal(ours.problem_data.sd_vec, ref.problem_data.sd_vec)
    np.testing.assert_array_equal(ours.problem_data.K, ref.problem_data.K)
    for a, b in zip(
        ours.compute_parameterization(0.0, 0.0, return_data=True),
        ref.compute_parameterization(0.0, 0.0, return_data=True),
        strict=True,
    ):
        np.testing.assert_array_equal(a, b)
    assert ours.compute_trajectory().duration == ref.compute_trajectory().duration


def test_seidel_toppra_reports_an_uncontrollable_path_as_toppra_does():
    s = np.linspace(0.0, 1.0, 5)
    path = spline_path(s, np.stack([s, s, s, s], axis=1))
    grid = np.linspace(0.0, 1.0, 30)
    # an acceleration that must stay above 1 rad/s^2 on every joint: no rest-to-rest timing
    alim = np.stack([np.full(4, 1.0), np.full(4, 2.0)], axis=1)
    constraints = [ta_constraint.JointAccelerationConstraint(alim)]
    ref = ta_algo.TOPPRA(constraints, path, gridpoints=grid, solver_wrapper="seidel")
    ref.compute_parameterization(0.0, 0.0)
    ours = SeidelTOPPRA(constraints, path, grid)
    ours.compute_parameterization(0.0, 0.0)
    code = ta_algo.ParameterizationReturnCode.FailUncontrollable
    assert ours.problem_data.return_code == ref.problem_data.return_code == code
