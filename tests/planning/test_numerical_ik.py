"""Drake's numerical IK on the arm's URDF against the closed form: the same tool poses, the
same joint angles where the closed form's branch is the one reached, clear errors."""

import numpy as np
import pytest

from pegbot.planning.exceptions import InvalidInputError, NumericalIKError
from pegbot.planning.kinematics import ArmKinematics
from pegbot.planning.numerical_ik import NumericalIK

POSES = 300
POSE_TOL_M = 1e-6  # the agreement between the two solvers
AXIS_TOL = 1e-6  # the tool axes' difference (unit vectors)
ANGLE_TOL_RAD = 1e-6
FK_TOL_M = 1e-12


@pytest.fixture(scope="module")
def solvers(params):
    return ArmKinematics.from_params(params), NumericalIK(params)


def test_drakes_fk_of_the_urdf_is_the_closed_forms(params, solvers):
    kin, nik = solvers
    rng = np.random.default_rng(7)
    for q in rng.uniform(params.limits.lower, params.limits.upper, (50, 4)):
        p, axis = nik.tool_pose(q)
        assert np.linalg.norm(p - kin.tool_point(q)) < FK_TOL_M
        assert np.linalg.norm(axis - kin.tool_direction(q)) < FK_TOL_M


def test_numerical_ik_reaches_every_pose_the_closed_form_reaches(params, solvers):
    """Random joint angles within the limits give reachable tool poses; the numerical IK,
    started anywhere, puts the tool there, and its angles are one of the closed form's
    solutions of that pose."""
    kin, nik = solvers
    rng = np.random.default_rng(11)
    lo, hi = params.limits.lower, params.limits.upper
    for q in rng.uniform(lo, hi, (POSES, 4)):
        p, d = kin.tool_point(q), kin.tool_direction(q)
        q_num = nik.solve(p, d, rng.uniform(lo, hi))
        assert np.all(q_num >= lo - 1e-9) and np.all(q_num <= hi + 1e-9)
        assert np.linalg.norm(kin.tool_point(q_num) - p) < POSE_TOL_M
        assert np.linalg.norm(kin.tool_direction(q_num) - d) < AXIS_TOL
        closed = kin.ik_all(p, float(kin.pitch(q)))
        wrapped = [np.angle(np.exp(1j * (s.q - q_num))) for s in closed]
        assert min(np.max(np.abs(w)) for w in wrapped) < ANGLE_TOL_RAD, (q, q_num)


def test_an_unreachable_target_is_an_error_that_says_how_near_it_came(solvers):
    _, nik = solvers
    with pytest.raises(NumericalIKError) as e:
        nik.solve([1.0, 0.0, 0.2], [1.0, 0.0, 0.0])
    assert e.value.best_miss_m > 0.5 and "starts" in str(e.value)
    with pytest.raises(InvalidInputError):
        nik.solve([np.nan, 0.0, 0.0], [1.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError):
        nik.solve([0.1, 0.0, 0.0], [0.0, 0.0, 0.0])
