"""The batched recursive Newton-Euler chain against Drake's inverse dynamics, and the
properties of the mass matrix it implies."""

import numpy as np
import pytest

from pegbot.planning.dynamics import ArmDynamics
from pegbot.planning.rnea import SerialChain

AGREE_NM = 1e-12  # N m: the chain and Drake compute the same sums
N_STATES = 200


@pytest.fixture(scope="module")
def dyn(params):
    return ArmDynamics(params)


def test_the_chain_reproduces_drakes_inverse_dynamics(dyn, params, rng):
    assert dyn.chain is not None  # the arm is a plain revolute chain: the batched path is in use
    q = rng.uniform(params.limits.lower, params.limits.upper, (N_STATES, 4))
    qd = rng.uniform(-6.0, 6.0, (N_STATES, 4))
    qdd = rng.uniform(-40.0, 40.0, (N_STATES, 4))
    ref = np.array([dyn.inverse_dynamics(a, b, c) for a, b, c in zip(q, qd, qdd, strict=True)])
    np.testing.assert_allclose(dyn.inverse_dynamics_along(q, qd, qdd), ref, rtol=0, atol=AGREE_NM)


def test_the_implied_mass_matrix_is_symmetric_positive_definite(dyn, params, rng):
    chain = dyn.chain
    for q in rng.uniform(params.limits.lower, params.limits.upper, (20, 4)):
        zero = np.zeros((4, 4))
        Q = np.repeat(q[None], 4, axis=0)
        M = (chain.inverse_dynamics(Q, zero, np.eye(4)) - chain.inverse_dynamics(Q, zero, zero)).T
        np.testing.assert_allclose(M, M.T, atol=AGREE_NM)
        assert np.all(np.linalg.eigvalsh(M) > 0)


def test_gravity_alone_is_what_holds_the_arm(dyn, params, rng):
    q = rng.uniform(params.limits.lower, params.limits.upper, (10, 4))
    tau = dyn.inverse_dynamics_along(q, np.zeros_like(q), np.zeros_like(q))
    np.testing.assert_allclose(tau, [dyn.gravity_torque(x) for x in q], atol=AGREE_NM)
    assert np.allclose(tau[:, 0], 0.0, atol=AGREE_NM)  # the yaw axis is vertical: no gravity torque


def test_a_plant_that_is_not_a_serial_revolute_chain_is_refused(params):
    from pegbot.models.plant import build_arm_plant

    plant = build_arm_plant(params).plant
    with pytest.raises(ValueError, match="does not follow"):
        SerialChain.from_plant(plant, ["yaw", "elbow", "shoulder", "wrist"])
