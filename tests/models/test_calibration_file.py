"""calibration.toml: an overlay of robot.toml whose keys and shapes are checked, and whose
estimates the model then follows."""

import numpy as np
import pytest

from pegbot.models import ParameterError, load_robot_params
from pegbot.models.calibration import X_CC_error, arm_overlay, write_calibration
from pegbot.models.params import calibrated_params
from pegbot.models.servo_codec import ServoCodec

ANGLE_TOL_RAD = 1e-9
POSE_TOL = 1e-9


def _write(tmp_path, text):
    path = tmp_path / "calibration.toml"
    path.write_text(text)
    return path


def test_an_arm_overlay_makes_the_codec_command_the_true_angle(params, rng):
    delta = rng.uniform(-0.12, 0.12, 4)
    cal = calibrated_params(params, arm_overlay(params, delta, [0, 0, 0], [0, 0, 0]))
    nominal, calibrated = ServoCodec.from_params(params), ServoCodec.from_params(cal)
    lo, hi = params.limits.lower + 0.13, params.limits.upper - 0.13
    q = np.clip(params.home_q + rng.uniform(-0.2, 0.2, 4), lo, hi)
    # the robot as built turns the calibrated counts for q into q: nominal decode + offset
    exact = calibrated.exact_counts(q)
    us = exact * params.pca9685.tick_s * 1e6
    q_true = np.array([c.pulse_us_to_joint(us[j]) for j, c in enumerate(params.calibrations)]) + delta
    assert np.allclose(q_true, q, atol=ANGLE_TOL_RAD)
    assert not np.allclose(nominal.exact_counts(q), exact)
    assert cal.as_built is params


def test_the_camera_overlay_is_the_mount_times_the_error(params):
    t, r = np.array([0.003, -0.002, 0.001]), np.array([0.02, -0.01, 0.03])
    cal = calibrated_params(params, arm_overlay(params, np.zeros(4), t, r))
    assert np.allclose(cal.camera.X_EC, params.camera.X_EC @ X_CC_error(t, r), atol=POSE_TOL)


def test_the_oscillator_scale_scales_the_commanded_pulses(params):
    cal = calibrated_params(params, arm_overlay(params, np.zeros(4), np.zeros(3), np.zeros(3), 1.01))
    for a, b in zip(params.calibrations, cal.calibrations, strict=True):
        assert np.allclose(np.array(b.pulse_us), 1.01 * np.array(a.pulse_us))


def test_the_measured_play_becomes_the_hosts_play(params, tmp_path):
    tables = arm_overlay(params, np.zeros(4), np.zeros(3), np.zeros(3), play_rad=0.0071)
    path = write_calibration(tmp_path / "calibration.toml", tables, {"method": "arm"})
    assert load_robot_params(None, path).servo.play_rad == 0.0071
    assert params.servo.play_rad != 0.0071
    none = arm_overlay(params, np.zeros(4), np.zeros(3), np.zeros(3), play_rad=-2e-5)  # noise about 0
    assert calibrated_params(params, none).servo.play_rad == 0.0
    assert "servo" not in arm_overlay(params, np.zeros(4), np.zeros(3), np.zeros(3))


def test_a_written_calibration_loads_back(params, tmp_path, rng):
    delta = rng.uniform(-0.1, 0.1, 4)
    tables = arm_overlay(params, delta, [0.001, 0, 0], [0, 0.01, 0])
    path = write_calibration(tmp_path / "sub" / "calibration.toml", tables, {"method": "arm", "views": 20})
    loaded = load_robot_params(None, path)
    direct = calibrated_params(params, tables)
    assert loaded.calibration_file == path
    assert np.allclose(loaded.camera.X_EC, direct.camera.X_EC)
    assert [c.joint_zero_horn_rad for c in loaded.calibrations] == [
        c.joint_zero_horn_rad for c in direct.calibrations
    ]


@pytest.mark.parametrize(
    ("text", "key"),
    [
        ("[servos.knee]\njoint_zero_horn_rad = 0.1\n", "servos.knee"),
        ("[servos.elbow]\nchannel = 3\n", "servos.elbow.channel"),
        ("[servos.elbow]\npulse_us = [500.0, 1500.0, 2500.0]\n", "servos.elbow.pulse_us"),
        ("[camera]\np_EC = [0.0, 0.0]\n", "camera.p_EC"),
        ("[camera]\nR_EC = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 2.0]]\n", "camera.R_EC"),
        ("[motors]\nmax_speed_m_s = 1.0\n", "motors"),
        ("[servo]\nstep_jolt_m = 0.001\n", "servo.step_jolt_m"),
        ("[servo]\nplay_rad = -0.001\n", "servo.play_rad"),
    ],
)
def test_a_calibration_that_does_not_match_the_robot_is_refused(tmp_path, text, key):
    path = _write(tmp_path, text)
    with pytest.raises(ParameterError) as e:
        load_robot_params(None, path)
    assert e.value.file == path
    assert e.value.key == key


def test_the_simulated_print_is_the_board_image_exactly():
    """The ChArUco print's rectangles, drawn back, are the board's black pixels."""
    from pegbot.models.charuco import CharucoSpec, black_rectangles

    image = CharucoSpec().image(px_per_m=2000)
    drawn = np.zeros(image.shape, bool)
    for c, r, w, h in black_rectangles(image):
        assert not drawn[r : r + h, c : c + w].any()  # no overlaps
        drawn[r : r + h, c : c + w] = True
    assert np.array_equal(drawn, image < 128)
