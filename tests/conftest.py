"""Shared fixtures: the packaged robot parameters and its kinematics, a plan file, and
pegbot-fw under simavr (`emu`, `uno`)."""

import os
import shutil
import subprocess
import sys
import tempfile

import numpy as np
import pytest

from pegbot.blas_threads import limit_blas_threads
from pegbot.models import load_robot_params
from pegbot.planning.kinematics import ArmKinematics
from pegbot.robot_io.firmware_loop.emulator import Emulator
from pegbot.robot_io.hardware.drivers import Uno
from pegbot.robot_io.hardware.serial_link import SerialLink

limit_blas_threads()  # as `pegbot` runs: its products are small (pegbot.blas_threads)

# a calibration file in the user's default location must not change what the tests see,
# and a calibration written to the default location must not land in the user's
os.environ["PEGBOT_CALIBRATION"] = ""
os.environ["XDG_CONFIG_HOME"] = tempfile.mkdtemp(prefix="pegbot-tests-config-")
os.environ["XDG_STATE_HOME"] = tempfile.mkdtemp(prefix="pegbot-tests-state-")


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


def run_pegbot(*args, timeout=300, env=None, text=None):
    """The `pegbot` command in a subprocess (as a user runs it), `text` on its stdin; `env`
    over the tests' own (a variable given as None: unset)."""
    merged = None
    if env is not None:
        merged = {k: v for k, v in (os.environ | env).items() if v is not None}
    return subprocess.run(
        [sys.executable, "-m", "pegbot", *map(str, args)],
        input=text,
        capture_output=True,
        text=True,
        timeout=timeout,
        env=merged,
    )


@pytest.fixture(scope="session")
def plan_file(tmp_path_factory):
    """A plan of the demo insertion written by `pegbot plan --out`."""
    out = tmp_path_factory.mktemp("plan") / "plan.json"
    r = run_pegbot(*DEMO_PLAN_ARGS, "--out", out)
    assert r.returncode == 0, r.stderr
    return out


# pegbot-fw under simavr, for the tests that need the board: skipped without the toolchain
# (failed where PEGBOT_REQUIRE_EMULATOR is set, as in CI)
def require_toolchain():
    if shutil.which("avr-gcc") is None or not os.path.exists("/usr/include/simavr/sim_avr.h"):
        if os.environ.get("PEGBOT_REQUIRE_EMULATOR"):
            pytest.fail("the AVR toolchain or libsimavr is missing but PEGBOT_REQUIRE_EMULATOR is set")
        pytest.skip("needs gcc-avr, avr-libc, arduino-core-avr, libsimavr-dev, libelf-dev")


@pytest.fixture(scope="module")
def emu():
    require_toolchain()
    with Emulator(realtime=True) as e:
        yield e


@pytest.fixture
def uno(emu, params, tmp_path):
    link = SerialLink(emu.pty, timeout_s=0.2, log_path=tmp_path / "lines.jsonl")
    board = Uno(link, params)
    board.connect()  # opening the port reset the board: wait for its sketch
    yield board
    link.close()


def last_servo_counts(emu):
    counts = {}
    for _, _, (ch, c) in emu.events("SERVO"):
        counts[int(ch)] = int(c)
    return counts


def ros2_messages(path):
    """(topic, decoded message) of every message in the MCAP at `path`, read by mcap_ros2's
    decoder: an independent reader (neither rosbags nor pegbot's)."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for _, channel, _, msg in reader.iter_decoded_messages():
            yield channel.topic, msg
