"""A calibration belongs to one robot: each robot (and id) keeps its own file, one made in
simulation stays with the simulator and never drives the real arm, one made for another
robot is refused, and the one file of every robot from before is read as the packaged
robot's (a file naming no robot, named by hand, is the reader's choice)."""

import json

import numpy as np
import pytest

from pegbot.models.calibration import write_calibration
from pegbot.models.params import PACKAGED_ROBOT
from tests.conftest import run_pegbot

KEYS = "]]]]" + "+" * 3 + "\n" + "]" + "+" * 5 + "\n"  # the gauge's two points (test_jog.py)
OFFSET_TOL_RAD = np.radians(0.3)  # a simulated calibration recovers its scenario's joint offsets
ROBOT_META = {"method": "servo", "robot": PACKAGED_ROBOT, "id": "default", "source": "/dev/ttyACM0"}
ELBOW = {
    "servos": {
        "elbow": {"pulse_us": [1000.0, 2100.0], "horn_angle_rad": [0.7853981633974483, 2.356194490192345]}
    }
}


@pytest.fixture
def user(tmp_path):
    """A user without $PEGBOT_CALIBRATION whose config folder starts empty: (run, config)."""
    home = {"PEGBOT_CALIBRATION": None, "XDG_CONFIG_HOME": str(tmp_path / "config")}

    def pegbot(*args, text=None, extra=None):
        return run_pegbot(*args, timeout=600, env=home | (extra or {}), text=text)

    return pegbot, tmp_path / "config" / "pegbot"


def files(config):
    return sorted(str(p.relative_to(config)) for p in config.rglob("*.toml"))


def grey_frames(folder, n=60):
    import cv2

    folder.mkdir()
    for i in range(n):  # more frames than a 1 s search reads
        cv2.imwrite(str(folder / f"{i:04d}.png"), np.full((480, 640, 3), 180, np.uint8))
    return folder


def test_a_simulated_calibration_stays_with_the_simulator(user, emu, tmp_path):
    pegbot, config = user
    r = pegbot("calibrate", "servo", "elbow", "--sim", "--json", text=KEYS)
    assert r.returncode == 0, r.stderr
    sim_file = config / "calibration" / PACKAGED_ROBOT / "sim" / "default.toml"
    data = json.loads(r.stdout.strip().splitlines()[-1])
    assert data["out"] == str(sim_file) and "pegbot sim, demo and eval read it" in data["note"]
    assert files(config) == [f"calibration/{PACKAGED_ROBOT}/sim/default.toml"]  # nothing of the robot's
    model = json.loads(pegbot("model", "--json").stdout)
    assert model["calibration"] is None and model["sim_calibration"] == str(sim_file)

    # the real robot's run: none in force, and it says so
    cam = grey_frames(tmp_path / "camera")
    run = ("run", "--port", emu.pty, "--camera", cam, "--search-timeout", "1.0")
    r = pegbot(*run)
    assert r.returncode == 1, r.stderr  # the mission ran (and found nothing): not refused
    assert f"calibration: none ({PACKAGED_ROBOT} as drawn" in r.stderr
    # named by the flag or the environment, it is refused before the port is opened
    for given, extra in (("--calibration", None), (None, {"PEGBOT_CALIBRATION": str(sim_file)})):
        args = (
            ("jog", "--port", emu.pty, "--joint", "elbow", "--to", "0.1")
            if given is None
            else ("park", "--port", emu.pty, given, sim_file)
        )
        r = pegbot(*args, extra=extra)
        assert r.returncode == 2 and "made in simulation" in r.stderr and str(sim_file) in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr

    # the robot's own calibration is what the run reads, and it says so
    real = write_calibration(config / "calibration" / PACKAGED_ROBOT / "default.toml", ELBOW, ROBOT_META)
    r = pegbot(*run)
    assert r.returncode == 1 and f"calibration: {real}, {PACKAGED_ROBOT}'s" in r.stderr, r.stderr


def test_reading_none_writes_nothing_and_the_two_kinds_never_mix(user, tmp_path):
    pegbot, config = user
    r = pegbot("calibrate", "servo", "elbow", "--sim", "--calibration", "none", text=KEYS)
    assert r.returncode == 0 and "nothing written" in r.stdout, r.stderr
    assert files(config) == []
    real = write_calibration(tmp_path / "real.toml", ELBOW, ROBOT_META)
    before = real.read_bytes()
    r = pegbot("calibrate", "servo", "elbow", "--sim", "--out", real, text=KEYS)
    assert r.returncode == 2 and "made on the robot (/dev/ttyACM0)" in r.stderr, r.stderr
    assert real.read_bytes() == before
    other = write_calibration(tmp_path / "other.toml", ELBOW, ROBOT_META | {"robot": "lekiwi"})
    r = pegbot("calibrate", "servo", "elbow", "--sim", "--out", other, text=KEYS)
    assert r.returncode == 2 and "robot 'lekiwi'" in r.stderr, r.stderr
    # an id of its own: another file beside the first
    r = pegbot("calibrate", "servo", "elbow", "--sim", "--id", "bench", text=KEYS)
    assert r.returncode == 0, r.stderr
    assert files(config) == [f"calibration/{PACKAGED_ROBOT}/sim/bench.toml"]


def test_a_calibration_of_another_robot_is_refused_and_the_old_file_is_the_packaged_robots(user, tmp_path):
    pegbot, config = user
    other = write_calibration(tmp_path / "lekiwi.toml", ELBOW, ROBOT_META | {"robot": "lekiwi"})
    for command in (("model",), ("plan", "--hole", "0.02", "-0.24", "0.06")):
        r = pegbot(*command, "--calibration", other)
        assert r.returncode == 2 and "a calibration of robot 'lekiwi', not of 'tracked4r'" in r.stderr, (
            r.stderr
        )
        assert len(r.stderr.strip().splitlines()) == 1
    # the one file of every robot, from before: read as the packaged robot's, with a line
    legacy = write_calibration(config / "calibration.toml", ELBOW, {"method": "servo"})
    r = pegbot("model", "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["calibration"] == str(legacy)
    assert f"pegbot model: note: reading {legacy} as {PACKAGED_ROBOT}'s calibration" in r.stderr
    quiet = pegbot("model", "--json", "-q")  # the same, its note hidden
    assert quiet.returncode == 0 and quiet.stdout == r.stdout and quiet.stderr == ""
    # a builder's robot (its folder's name) does not take it
    mine = tmp_path / "myarm"
    r = pegbot("model", "new", "--out", mine, "--a", 0.12, 0.15, 0.09)
    assert r.returncode == 0, r.stderr
    r = pegbot("model", "--params", mine / "robot.toml", "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["calibration"] is None, r.stderr
    assert json.loads(r.stdout)["robot_name"] == "myarm"
    r = pegbot("model", "--params", mine / "robot.toml", "--calibration", legacy)
    assert r.returncode == 0 and "note" not in r.stderr, r.stderr  # named by hand: the reader's choice
    # what pegbot writes names its robot, and only that robot reads it
    r = pegbot(
        "calibrate",
        "servo",
        "elbow",
        "--sim",
        "--params",
        mine / "robot.toml",
        "--out",
        tmp_path / "m.toml",
        text=KEYS,
    )
    assert r.returncode == 0, r.stderr
    r = pegbot("model", "--calibration", tmp_path / "m.toml")
    assert r.returncode == 2 and "a calibration of robot 'myarm', not of 'tracked4r'" in r.stderr, r.stderr


@pytest.mark.slow
def test_two_simulated_calibrations_each_recover_their_own_offsets(user, tmp_path):
    """Each simulated robot is drawn anew: the second calibration does not start from the
    first's offsets, and neither lands where the real robot's commands read."""
    pegbot, config = user
    drawn = {
        "a": [-0.0599, -0.0507, 0.0790, -0.1026],
        "b": [0.0712, 0.0433, -0.0655, 0.0581],
    }
    for name, offsets in drawn.items():
        scenario = tmp_path / f"{name}.toml"
        scenario.write_text(f"[calibration_error]\njoint_offsets = {offsets}\n")
        r = pegbot("calibrate", "arm", "--sim", "--scenario", scenario, "--json")
        assert r.returncode == 0, r.stderr
        found = np.array(json.loads(r.stdout)["joint_offsets_rad"])
        assert np.abs(found - offsets).max() <= OFFSET_TOL_RAD, (name, found, offsets)
    assert files(config) == [f"calibration/{PACKAGED_ROBOT}/sim/default.toml"]
    r = pegbot("model", "--json")
    assert json.loads(r.stdout)["calibration"] is None
