"""`pegbot execute` plays exactly the PCA9685 counts a plan was verified with, and refuses
plan files it cannot trust."""

import json

import numpy as np
import pytest

from pegbot.models import DEFAULT_PARAMS_FILE
from pegbot.models.servo_codec import ServoCodec
from pegbot.planning.planner import VerifiedPlanner
from pegbot.planning.servo_frames import ServoState
from pegbot.robot_io.firmware_loop.emulator import Emulator
from tests.conftest import DEMO_PLAN_ARGS, require_toolchain, run_pegbot

FIGURE_TOL_M = 1e-9  # the same counts through the same arithmetic


@pytest.fixture(scope="module")
def demo(params):
    planner = VerifiedPlanner(params)
    hole = [float(x) for x in DEMO_PLAN_ARGS[2:5]]
    axis = [float(x) for x in DEMO_PLAN_ARGS[6:9]]
    vp = planner.plan(hole, axis)
    return planner, vp


@pytest.fixture
def plan_path(demo, tmp_path):
    planner, vp = demo
    path = tmp_path / "plan.json"
    path.write_text(json.dumps(planner.to_json(vp)))
    return path


@pytest.mark.slow
def test_execute_on_the_emulated_uno_sends_the_verified_counts(demo, plan_path, params):
    require_toolchain()
    planner, vp = demo
    codec = ServoCodec.from_params(params)
    with Emulator(realtime=True) as emu:
        r = run_pegbot("execute", plan_path, "--port", emu.pty, "--timeout", "0.3", timeout=120)
        assert r.returncode == 0, r.stderr
        written = {}
        for _, _, (ch, c) in emu.events("SERVO"):
            written.setdefault(int(ch), []).append(int(c))
    n = len(vp.frames.t)
    got = np.array([written[int(ch)][-n:] for ch in codec.channels]).T  # joint order
    np.testing.assert_array_equal(got, vp.frames.counts)
    # where those register values put the tool: decoded, less the servos' sag, in their
    # play (behind each servo's last move, from the first frame on), through FK
    q_planned = vp.frames.q_planned
    quantizer = planner.quantizer
    sag = quantizer.sag(q_planned, vp.plan.evaluate(vp.frames.t, 1), vp.plan.evaluate(vp.frames.t, 2))
    tau = quantizer.holding_torque(q_planned)
    q_settled, state = [], None
    for k, counts in enumerate(got):
        q_settled.append(quantizer.settled(counts, sag[k], tau[k], state)[0][0])
        state = (ServoState.at(counts) if state is None else state).after(counts)
    kin = quantizer.kin
    p_tool = kin.tool_point(np.array(q_settled))
    on_line = vp.frames.on_line
    err = np.linalg.norm(p_tool - kin.tool_point(q_planned), axis=1)[on_line]
    assert err.max() <= vp.frames.insertion_error_m + FIGURE_TOL_M
    # off the hole's axis: within the plan's own quantisation figure plus its path deviation
    a, p = vp.plan.hole.axis_B, vp.plan.hole.p_BH
    rel = p_tool[on_line] - p
    lateral = np.linalg.norm(rel - np.outer(rel @ a, a), axis=1)
    assert lateral.max() <= vp.frames.insertion_error_m + vp.report.insertion_deviation_m + FIGURE_TOL_M
    assert vp.frames.insertion_error_m < planner.clearance_m


def test_dry_run_prints_the_count_lines(plan_path, demo, params):
    _, vp = demo
    r = run_pegbot("execute", plan_path, "--dry-run", timeout=120)
    assert r.returncode == 0, r.stderr
    lines = [line for line in r.stdout.splitlines() if " S " in line]
    assert len(lines) == len(vp.frames.t)
    first = [int(x) for x in lines[0].split(" S ")[1].split("*")[0].split()]
    assert first == list(ServoCodec.from_params(params).to_channels(vp.frames.counts[0]))


def test_an_older_plan_format_is_refused_with_what_to_do(plan_path):
    data = json.loads(plan_path.read_text())
    data["format"] = "pegbot-plan/1"
    plan_path.write_text(json.dumps(data))
    r = run_pegbot("execute", plan_path, "--dry-run", timeout=120)
    assert r.returncode == 2
    assert "pegbot plan --out" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_a_plan_for_another_calibration_is_refused(plan_path, tmp_path):
    robot = DEFAULT_PARAMS_FILE
    text = robot.read_text().replace("pulse_us = [500.0, 2500.0]", "pulse_us = [510.0, 2490.0]", 1)
    text = text.replace('urdf = "arm.urdf"', f'urdf = "{robot.parent / "arm.urdf"}"')
    text = text.replace('urdf = "car.urdf"', f'urdf = "{robot.parent / "car.urdf"}"')
    other = tmp_path / "robot.toml"
    other.write_text(text)
    r = run_pegbot("execute", plan_path, "--dry-run", "--params", other, timeout=120)
    assert r.returncode == 3
    assert "another servo calibration" in r.stderr


def test_tampered_counts_are_refused(plan_path):
    data = json.loads(plan_path.read_text())
    data["servo_frames"]["counts"][10][1] += 40  # about 0.3 rad off the plan
    plan_path.write_text(json.dumps(data))
    r = run_pegbot("execute", plan_path, "--dry-run", timeout=120)
    assert r.returncode == 3
    assert "stray from the plan" in r.stderr
