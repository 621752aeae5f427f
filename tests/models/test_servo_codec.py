"""The servo codec against an independent recomputation from robot.toml's figures."""

import numpy as np

from pegbot.models.servo_codec import ServoCodec

ANGLE_TOL_RAD = 1e-12


def test_counts_decode_as_the_datasheet_and_calibration_say(params):
    codec = ServoCodec.from_params(params)
    pca = params.pca9685
    prescale = round(pca.oscillator_hz / (pca.steps * pca.frame_hz)) - 1
    tick_us = (prescale + 1) / pca.oscillator_hz * 1e6  # 4.88 us at 50 Hz
    counts = np.arange(110, 500)
    for j, cal in enumerate(params.calibrations):
        (p0, p1), (h0, h1) = cal.pulse_us, cal.horn_angle_rad
        horn = h0 + (counts * tick_us - p0) * (h1 - h0) / (p1 - p0)
        want = (horn - cal.joint_zero_horn_rad) / cal.direction
        c4 = np.zeros((counts.size, 4), int)
        c4[:, j] = counts
        np.testing.assert_allclose(codec.decode(c4)[:, j], want, atol=ANGLE_TOL_RAD)


def test_encode_is_the_nearest_count_and_decode_inverts_it(params, rng):
    codec = ServoCodec.from_params(params)
    q = rng.uniform(params.limits.lower, params.limits.upper, size=(2000, 4))
    counts = codec.encode(q)
    inside = (counts > codec.count_min) & (counts < codec.count_max)
    assert np.all(np.abs(codec.exact_counts(q) - counts)[inside] <= 0.5)
    np.testing.assert_array_equal(codec.encode(codec.decode(counts)), counts)
    assert np.all((counts >= codec.count_min) & (counts <= codec.count_max))


def test_commands_are_clamped_to_the_joint_limits_and_pulse_range(params):
    codec = ServoCodec.from_params(params)
    far = codec.encode(np.array([params.limits.upper + 5.0, params.limits.lower - 5.0]))
    assert np.all((far >= codec.count_min) & (far <= codec.count_max))
    np.testing.assert_array_equal(far[0], codec.encode(params.limits.upper))
    tick_us = params.pca9685.tick_s * 1e6
    for j, cal in enumerate(params.calibrations):
        assert codec.count_min[j] * tick_us >= cal.pulse_min_us
        assert codec.count_max[j] * tick_us <= cal.pulse_max_us


def test_channel_order_round_trips(params):
    codec = ServoCodec.from_params(params)
    counts = np.array([201, 302, 403, 504])
    wire = codec.to_channels(counts)
    for j, cal in enumerate(params.calibrations):
        assert wire[cal.channel] == counts[j]
    np.testing.assert_array_equal(codec.from_channels(wire), counts)


def test_the_codec_is_each_servos_own_calibration_bit_for_bit(params, rng):
    """The codec works on the four servos as arrays; ServoCalibration, one servo at a time,
    is what the jog tool and the calibration read: the two agree exactly, in range or not."""
    for p in (params, params.as_built):
        codec = ServoCodec.from_params(p)
        q = rng.uniform(-4.0, 4.0, size=(500, 4))
        q_in = codec.clamp(q)
        us = np.stack([c.joint_to_pulse_us(q_in[:, j]) for j, c in enumerate(p.calibrations)], axis=-1)
        np.testing.assert_array_equal(codec.exact_counts(q), us * 1e-6 / p.pca9685.tick_s)
        counts = rng.uniform(50.0, 600.0, size=(500, 4))
        pulse = counts * p.pca9685.tick_s * 1e6
        want = np.stack([c.pulse_us_to_joint(pulse[:, j]) for j, c in enumerate(p.calibrations)], axis=-1)
        np.testing.assert_array_equal(codec.decode(counts), want)
