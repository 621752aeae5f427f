"""Shared fixtures: the packaged robot parameters and its kinematics."""

import os
import subprocess
import sys

import numpy as np
import pytest
from pegbot.models import load_robot_params
from pegbot.planning.kinematics import ArmKinematics

# a calibration file in the user's default location must not change what the tests see
os.environ["PEGBOT_CALIBRATION"] = ""


@pytest.fixture(scope="session")
def params():
    return load_robot_params()


@pytest.fixture(scope="session")
def kin(params):
    return ArmKinematics.from_params(params)


@pytest.fixture
def rng():
    return np.random.default_rng(20261212)


DEMO_PLAN_ARGS = ("plan", "--hole", "0", "-0.25", "0.05", "--axis", "0", "-1", "0")


def run_pegbot(*args, timeout=300):
    """The `pegbot` command in a subprocess (as a user runs it)."""
    return subprocess.run(
        [sys.executable, "-m", "pegbot", *map(str, args)], capture_output=True, text=True, timeout=timeout
    )


@pytest.fixture(scope="session")
def plan_file(tmp_path_factory):
    """A plan of the demo insertion written by `pegbot plan --out`."""
    out = tmp_path_factory.mktemp("plan") / "plan.json"
    r = run_pegbot(*DEMO_PLAN_ARGS, "--out", out)
    assert r.returncode == 0, r.stderr
    return out
