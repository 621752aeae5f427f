"""The parameter file loader: typed values, and errors that name the key and the file."""

import math
import re

import numpy as np
import pytest

from pegbot.models import DEFAULT_PARAMS_FILE, ModelFileError, ParameterError, load_robot_params


def _write_variant(tmp_path, old: str, new: str):
    text = DEFAULT_PARAMS_FILE.read_text()
    assert old in text
    path = tmp_path / "robot.toml"
    path.write_text(text.replace(old, new, 1))
    for name in ("arm.urdf", "car.urdf"):
        (tmp_path / name).write_text((DEFAULT_PARAMS_FILE.parent / name).read_text())
    return path


def test_defaults_are_typed_and_match_spec(params):
    assert params.joint_names == ("yaw", "shoulder", "elbow", "wrist")
    assert params.dh.a == (0.0, 0.1004, 0.170, 0.095)
    assert params.dh.l1 == 0.023
    assert params.camera.intrinsics.fx == 615.899
    assert params.pca9685.prescale == 121
    assert params.pca9685.tick_s == pytest.approx(4.88e-6, rel=1e-3)
    R = params.camera.R_EC
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)


def test_servo_figures_interpolate_in_voltage(params):
    s = params.servo
    assert s.stall_torque(4.8) == pytest.approx(0.92)
    assert s.stall_torque(6.0) == pytest.approx(1.08)
    assert s.stall_torque(5.4) == pytest.approx(1.00)
    assert s.no_load_speed(4.8) == pytest.approx(math.radians(60) / 0.17, rel=1e-2)
    with pytest.raises(ValueError, match="outside"):
        s.stall_torque(9.0)


def test_calibration_round_trip_and_clamp(params, rng):
    for cal in params.calibrations:
        lo, hi = params.limits.lower, params.limits.upper
        i = params.joint_names.index(cal.joint)
        q = rng.uniform(lo[i], hi[i], 200)
        np.testing.assert_allclose(cal.pulse_us_to_joint(cal.joint_to_pulse_us(q)), q, atol=1e-9)
        assert np.all(cal.joint_to_pulse_us(np.array([-10.0, 10.0])) >= cal.pulse_min_us)
        assert np.all(cal.joint_to_pulse_us(np.array([-10.0, 10.0])) <= cal.pulse_max_us)


@pytest.mark.parametrize(
    "old, new, key",
    [
        ("channel = 1\n", "", "servos.shoulder.channel"),
        ("fx = 615.899", "fx = -1.0", "camera.fx"),
        ("fx = 615.899", 'fx = "big"', "camera.fx"),
        ("peg_radius_m = 0.004", "peg_radius_m = 0.004\npeg_colour = 3", "tool.peg_colour"),
        ("direction = -1", "direction = 0", "servos.yaw.direction"),
        ("p_EC = [-0.1195, 0.04, 0.0]", "p_EC = [0.0, 0.0]", "camera.p_EC"),
        ("R_EC = [[0.0, -0.1395431146442365,", "R_EC = [[0.0, -0.5,", "camera.R_EC"),
        ("supply_voltage_v = 6.0", "supply_voltage_v = 12.0", "servo.supply_voltage_v"),
        ('urdf = "arm.urdf"', 'urdf = "nothere.urdf"', "arm.urdf"),
        # cross-field checks of the dataclasses name the key too
        ("depth_max_m = 3.0", "depth_max_m = 0.1", "camera.depth_max_m"),
        ('profile = "424x240"', 'profile = "400x300"', "camera.depth.profile"),
        ('"424x240" = 0.105', '"424x240" = -0.105', "camera.depth.min_z_m.424x240"),
        ("alpha = [1.5707963267948966,", "alpha = [1.0,", "arm.dh.alpha"),
        ("dead_zone_m_s = 0.02", "dead_zone_m_s = 0.5", "motors.dead_zone_m_s"),
        ("frame_rate_hz = 30.0", "frame_rate_hz = 0.0", "camera.frame_rate_hz"),
        ("play_rad = 0.005\n", "play_rad = -0.005\n", "servo.play_rad"),
        ("play_rad = 0.005\n", "", "servo.play_rad"),  # a robot.toml of an earlier release
        ("step_jolt_m = 0.0005\n", "step_jolt_m = 0.8\n", "servo.step_jolt_m"),
    ],
)
def test_bad_key_names_key_and_file(tmp_path, old, new, key):
    path = _write_variant(tmp_path, old, new)
    with pytest.raises(ParameterError) as info:
        load_robot_params(path)
    assert info.value.key == key
    assert info.value.file == path
    assert re.search(re.escape(str(path)), str(info.value))


def test_unreadable_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("[arm\n")
    with pytest.raises(ModelFileError, match="not valid TOML"):
        load_robot_params(bad)
    with pytest.raises(ModelFileError, match="cannot read"):
        load_robot_params(tmp_path / "missing.toml")
