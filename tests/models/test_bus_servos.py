"""Bus servos in robot.toml ([bus], [servos.*] by ID) and their codec: joint angles to
encoder steps, and the tables a robot's parts need, each refused in one line."""

import math
import shutil

import numpy as np
import pytest

from pegbot.models.exceptions import ParameterError
from pegbot.models.params import ROBOTS_DIR, load_robot_params
from pegbot.models.servo_codec import BusServoCodec, ServoCodec

LEKIWI = ROBOTS_DIR / "lekiwi"
CAD_ZERO_RAD = (0.0, 1.32701, -1.28848, -0.03853)  # where robot.toml puts each servo at step 2048
HALF_STEP_RAD = math.pi / 4096


@pytest.fixture(scope="module")
def lekiwi():
    return load_robot_params(LEKIWI / "robot.toml")


def test_the_codec_is_the_buss_and_the_cads_zero_is_step_2048(lekiwi):
    codec = ServoCodec.from_params(lekiwi)
    assert isinstance(codec, BusServoCodec) and codec.frame_hz == lekiwi.bus.command_rate_hz
    np.testing.assert_allclose(codec.exact_counts(np.array(CAD_ZERO_RAD)), 2048.0, atol=0.01)
    assert codec.channels.tolist() == [1, 2, 3, 4] and codec.count_sign.tolist() == [-1, -1, -1, -1]


def test_steps_round_trip_within_half_a_step_and_stay_in_range(lekiwi, rng):
    codec = ServoCodec.from_params(lekiwi)
    q = rng.uniform(lekiwi.limits.lower, lekiwi.limits.upper, (2000, 4))
    steps = codec.encode(q)
    assert ((steps >= codec.count_min) & (steps <= codec.count_max)).all()
    assert np.abs(codec.decode(steps) - q).max() <= HALF_STEP_RAD + 1e-12
    assert lekiwi.servo_narrowed == ()  # the step ranges hold the URDF's limits


def robot_toml(tmp_path, edit):
    """LeKiwi's folder copied to tmp_path, its robot.toml's text passed through `edit`."""
    folder = tmp_path / "lekiwi"
    shutil.copytree(LEKIWI, folder)
    path = folder / "robot.toml"
    path.write_text(edit(path.read_text()))
    return path


PCA = "[pca9685]\noscillator_hz = 25000000.0\nsteps = 4096\nframe_hz = 50.0\ni2c_address = 64\n\n"


@pytest.mark.parametrize(
    ("edit", "key", "why"),
    [
        (lambda t: t.replace("\n[bus]\n", "\n" + PCA + "[bus]\n"), "bus", "has both [pca9685] and [bus]"),
        (lambda t: t.replace("\n[bus]\n", "\n[bus_old]\n"), "pca9685", "has neither"),
        (
            lambda t: t.replace("step_max = 3300", "step_max = 4200"),
            "servos.shoulder_pan",
            "step_max <= 4095",
        ),
        (lambda t: t.replace("id = 2\n", "id = 1\n"), "servos.*.id", "ids must differ"),
        (
            lambda t: t.replace("[omni]", "[omni_old]"),
            "motors",
            "the base is driven through [motors] or [omni]",
        ),
        (lambda t: t.replace("max_speed_m_s = 0.2", "max_speed_m_s = 0.5"), "omni", "the wheels' top speed"),
    ],
)
def test_a_table_the_parts_need_wrong_or_missing_is_refused_naming_it(tmp_path, edit, key, why):
    with pytest.raises(ParameterError) as e:
        load_robot_params(robot_toml(tmp_path, edit))
    assert e.value.key.startswith(key) and why in e.value.reason, (e.value.key, e.value.reason)
