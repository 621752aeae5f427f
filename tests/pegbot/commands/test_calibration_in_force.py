"""One calibration in force: `pegbot calibrate` writes where the commands read (the robot's
own file unless one is named; made in simulation, the simulator's), merges into what the
file holds, writes it whole or not at all, and says whether what it wrote is in force;
`run` says which file it uses."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from pegbot.models import ParameterError, load_robot_params
from pegbot.models.calibration import update_calibration, write_calibration
from pegbot.models.params import PACKAGED_ROBOT

# the gauge's two points, moving the horn by whole keys (tests/pegbot/commands/test_jog.py)
SERVO_META = {"method": "servo"}
KEYS = "]]]]" + "+" * 3 + "\n" + "]" + "+" * 5 + "\n"
KEYS_DOWN = KEYS.replace("+", "-")  # for the shoulder, whose home pose is near its upper limit


def pegbot(env, *args, text=None):
    return subprocess.run(
        [sys.executable, "-m", "pegbot", *map(str, args)],
        input=text,
        capture_output=True,
        text=True,
        timeout=300,
        env=env,
    )


@pytest.fixture
def user_env(tmp_path):
    """A user without $PEGBOT_CALIBRATION whose config folder is empty, and the file the
    packaged robot's calibrations made in simulation go to."""
    env = {k: v for k, v in os.environ.items() if k != "PEGBOT_CALIBRATION"}
    env["XDG_CONFIG_HOME"] = str(tmp_path / "config")
    return env, tmp_path / "config" / "pegbot" / "calibration" / PACKAGED_ROBOT / "sim" / "default.toml"


def test_calibrating_without_out_writes_the_file_the_commands_read(user_env):
    env, user_file = user_env
    r = pegbot(env, "model", "--json")
    assert json.loads(r.stdout)["calibration"] is None
    r = pegbot(env, "calibrate", "servo", "elbow", "--sim", "--json", text=KEYS)
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout.strip().splitlines()[-1])
    assert data["out"] == str(user_file) and "is tracked4r's calibration in force" in data["note"]
    r = pegbot(env, "model", "--json")
    assert json.loads(r.stdout)["sim_calibration"] == str(user_file)
    elbow = load_robot_params(None, user_file).calibrations[2]
    assert list(elbow.pulse_us) == data["pulse_us"]

    # a second servo joins the first instead of replacing it
    r = pegbot(env, "calibrate", "servo", "shoulder", "--sim", "--json", text=KEYS_DOWN)
    assert r.returncode == 0, r.stderr
    shoulder = json.loads(r.stdout.strip().splitlines()[-1])
    both = load_robot_params(None, user_file)
    assert list(both.calibrations[1].pulse_us) == shoulder["pulse_us"]
    assert list(both.calibrations[2].pulse_us) == data["pulse_us"]


def test_a_file_named_with_out_is_said_not_to_be_in_force(user_env, tmp_path):
    env, user_file = user_env
    out = tmp_path / "elsewhere.toml"
    r = pegbot(env, "calibrate", "servo", "elbow", "--sim", "--out", out, text=KEYS)
    assert r.returncode == 0, r.stderr
    assert f"{out} is not tracked4r's calibration in force" in r.stdout and f"--calibration {out}" in r.stdout
    r = pegbot(env, "calibrate", "servo", "elbow", "--sim", "--calibration", out, text=KEYS)
    assert r.returncode == 0, r.stderr
    assert f"{out} is not tracked4r's calibration in force" in r.stdout  # the simulator reads its own
    r = pegbot(env, "calibrate", "servo", "elbow", "--sim", "--out", user_file, text=KEYS)
    assert r.returncode == 0, r.stderr
    assert f"{user_file} is tracked4r's calibration in force" in r.stdout


def test_a_calibration_that_cannot_be_written_is_refused_before_it_runs(user_env, tmp_path):
    env, _ = user_env
    for out, why in ((tmp_path, "is a folder"), (tmp_path / "c.txt", "must end in .toml")):
        r = pegbot(env, "calibrate", "arm", "--sim", "--out", out)
        assert r.returncode == 2 and why in r.stderr and len(r.stderr.strip().splitlines()) == 1, r.stderr
    blocker = tmp_path / "file"
    blocker.write_text("")
    r = pegbot(env, "calibrate", "servo", "elbow", "--sim", "--out", blocker / "c.toml", text=KEYS)
    assert r.returncode == 2 and "is not a folder" in r.stderr


def test_an_update_merges_and_a_write_is_whole(params, tmp_path):
    path = tmp_path / "calibration.toml"
    update_calibration(path, {"servos": {"elbow": {"pulse_us": [900.0, 2000.0]}}}, SERVO_META, params)
    update_calibration(path, {"servos": {"wrist": {"pulse_us": [800.0, 2100.0]}}}, SERVO_META, params)
    with pytest.raises(ParameterError, match="us/rad"):  # a merge that would not load: not written
        update_calibration(path, {"servos": {"wrist": {"pulse_us": [1400.0, 1450.0]}}}, SERVO_META, params)
    cal = load_robot_params(None, path)
    assert list(cal.calibrations[2].pulse_us) == [900.0, 2000.0]
    assert list(cal.calibrations[3].pulse_us) == [800.0, 2100.0]
    before = path.read_bytes()
    with pytest.raises(TypeError):
        write_calibration(path, {"servos": {"elbow": {"pulse_us": object()}}}, {})
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == [path.name]
    assert np.isfinite(cal.calibrations[2].pulse_us).all()


@pytest.mark.slow
def test_a_first_build_in_simulation_reaches_a_calibrated_mission(user_env, tmp_path):
    """The README's path without hardware: calibrate the arm (no --out) on a robot whose
    joints and camera are off, the file lands where the simulator reads it (and no real
    robot's command), and the mission then runs with it and succeeds."""
    env, user_file = user_env
    scenario = tmp_path / "robot.toml"
    scenario.write_text(
        "[calibration_error]\n"
        "joint_offsets = [-0.0599, -0.0507, 0.0790, -0.1026]\n"
        "camera_offset = [0.0010, 0.0023, -0.0031]\n"
        "camera_rotation = [-0.0466, -0.0236, 0.0165]\n"
    )
    r = pegbot(env, "calibrate", "arm", "--sim", "--scenario", scenario, "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["out"] == str(user_file)
    r = pegbot(env, "model", "--json")
    assert json.loads(r.stdout)["sim_calibration"] == str(user_file)
    assert json.loads(r.stdout)["calibration"] is None
    r = pegbot(env, "sim", "--scenario", scenario, "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["success"]
