"""Times on toppra's grid from its own path-velocity profile."""

import numpy as np
import toppra.algorithm as ta_algo
import toppra.constraint as ta_constraint
from pegbot.planning.trajectories import grid_times, spline_path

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
