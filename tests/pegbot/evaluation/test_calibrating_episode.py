"""A `--calibrate` episode's calibration: what it recovered, against the drawn robot, and
the model it hands the mission."""

import numpy as np
import pytest

from pegbot.evaluation import draw_scenario
from pegbot.evaluation.episodes import calibrate_episode
from tests.pegbot.calibration.test_robots import PLAY_TOL_RAD, SWEEP

JOINT_TOL_RAD = np.radians(0.5)


@pytest.mark.slow
def test_a_calibrating_episode_hands_the_mission_the_measured_robot(params):
    scenario = draw_scenario(SWEEP, 2)  # a worn servo's play: 7.6 mrad, where robot.toml says 5
    calibrated, record, overlay = calibrate_episode(params, scenario)
    truth = scenario.flaws.servo_backlash_rad
    assert abs(truth - params.servo.play_rad) > 2e-3
    assert abs(record["play_error_rad"]) < PLAY_TOL_RAD
    assert calibrated.servo.play_rad == pytest.approx(truth + record["play_error_rad"], abs=1e-12)
    assert overlay["servo"]["play_rad"] == calibrated.servo.play_rad
    assert record["joint_offset_error_max_rad"] < JOINT_TOL_RAD and record["held"] == []
