"""Shared fixtures: the packaged robot parameters and its kinematics."""

import numpy as np
import pytest

from models import load_robot_params
from planning.kinematics import ArmKinematics


@pytest.fixture(scope="session")
def params():
    return load_robot_params()


@pytest.fixture(scope="session")
def kin(params):
    return ArmKinematics.from_params(params)


@pytest.fixture
def rng():
    return np.random.default_rng(20261212)
