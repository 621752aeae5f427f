"""`pegbot jog` and `pegbot calibrate servo` on the simulated robot: clamped targets, moves
within the speed limits, keys, the two recorded points in the calibration file."""

import json
import math

import numpy as np

from pegbot.arm_motion import joint_path
from pegbot.jog import Jogger, read_keys
from pegbot.models import load_robot_params
from pegbot.models.scenario import Scenario
from pegbot.robot_io.sim.simulated import SimulatedStation
from tests.conftest import run_pegbot

ANGLE_TOL_RAD = 1e-9


def test_joint_paths_keep_every_joint_within_its_speed(params, rng):
    speed = params.velocity_limits()
    frame_s = 1.0 / params.pca9685.frame_hz
    for _ in range(20):
        a, b = rng.uniform(params.limits.lower, params.limits.upper, (2, 4))
        path = joint_path(a, b, speed, frame_s)
        assert np.allclose(path[0], a) and np.allclose(path[-1], b)
        assert np.all(np.abs(np.diff(path, axis=0)) <= speed * frame_s + ANGLE_TOL_RAD)


def test_the_jogger_clamps_and_moves_at_the_speed_limit(params):
    station = SimulatedStation(params, Scenario())
    jog = Jogger(station, params, station.servo_echo())
    t0 = station.time()
    q = jog.set_joint(2, 5.0)  # far beyond the elbow's upper limit
    assert q[2] == params.limits.upper[2]
    moved = params.limits.upper[2] - params.home_q[2]
    assert station.time() - t0 >= moved / params.velocity_limits()[2] - 1.0 / params.pca9685.frame_hz


def test_keys_select_step_and_quit(params):
    import io

    keys = list(read_keys(io.StringIO("2+\x1b[A]-\nq")))
    assert keys == ["2", "+", "UP", "]", "-", "ENTER", "q"]
    station = SimulatedStation(params, Scenario())
    jog = Jogger(station, params, station.servo_echo())
    q0 = jog.q.copy()
    for k in keys[:-2]:
        assert jog.key(k)
    assert not jog.key("q")
    step = math.radians(1.0)
    assert math.isclose(jog.q[1] - q0[1], step + step - 2 * step, abs_tol=ANGLE_TOL_RAD)  # +1, +1, -2
    assert jog.joint == 1


def test_jog_one_shot_prints_the_pulse_and_count():
    r = run_pegbot("jog", "--sim", "--joint", "elbow", "--to", "-60", "--degrees", "--json")
    assert r.returncode == 0, r.stderr
    s = json.loads(r.stdout)
    params = load_robot_params()
    c = params.calibrations[2]
    assert math.isclose(s["q_rad"], math.radians(-60), abs_tol=ANGLE_TOL_RAD)
    assert math.isclose(s["pulse_us"], float(c.joint_to_pulse_us(math.radians(-60))), abs_tol=1e-6)
    r = run_pegbot("jog", "--sim", "--joint", "knee", "--to", "1")
    assert r.returncode == 2 and "joints are" in r.stderr
    r = run_pegbot("jog", "--joint", "elbow", "--to", "1")
    assert r.returncode == 2 and "--port" in r.stderr


def test_calibrate_servo_records_two_points_into_the_calibration_file(tmp_path):
    out = tmp_path / "calibration.toml"
    keys = "]]]]" + "+" * 3 + "\n" + "]" + "+" * 5 + "\n"
    r = run_pegbot_input(keys, "calibrate", "servo", "elbow", "--sim", "--out", out, "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout.strip().splitlines()[-1])
    params = load_robot_params(None, out)
    c = params.calibrations[2]
    assert list(c.pulse_us) == data["pulse_us"] and data["pulse_us"][1] > data["pulse_us"][0] + 100
    assert np.allclose(c.horn_angle_rad, [math.pi / 4, 3 * math.pi / 4])
    tick_us = params.pca9685.tick_s * 1e6
    assert all(abs(p / tick_us - round(p / tick_us)) < 1e-6 for p in data["pulse_us"])  # whole counts sent
    r = run_pegbot_input("+\n", "calibrate", "servo", "elbow", "--sim", "--out", tmp_path / "none.toml")
    assert r.returncode == 1 and not (tmp_path / "none.toml").exists()


def run_pegbot_input(text, *args):
    import subprocess
    import sys

    return subprocess.run(
        [sys.executable, "-m", "pegbot", *map(str, args)],
        input=text,
        capture_output=True,
        text=True,
        timeout=300,
    )
