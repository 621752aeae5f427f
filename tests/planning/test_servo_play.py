"""The host's model of where the servos settle (sag and play), against the simulated servos."""

from dataclasses import replace

import numpy as np
import pytest

from pegbot.models.scenario import Flaws, Scenario
from pegbot.planning.planner import VerifiedPlanner
from pegbot.planning.servo_frames import ServoState
from pegbot.robot_io.sim import ports
from pegbot.robot_io.sim.simulated import build_sim_diagram, make_simulator

SETTLE_S = 0.4
SETTLED_TOL_RAD = 3e-4  # the sim's PD settles within this of its static sag
WRIST_UNLOADED_RAD = 0.2  # the wrist tipped up: the peg and the camera balance about its axis


@pytest.fixture(scope="module")
def quantizer(params):
    return VerifiedPlanner(params).quantizer


def test_the_settled_angles_foresee_the_simulated_play(params, quantizer):
    """With the wrist tipped to where gravity barely loads it, its horn is left behind each
    move by half the play, either way; the loaded shoulder and elbow hang against their
    load whichever way they move. The host's settled angles say so, joint by joint."""
    flaws = replace(Flaws.ideal(), servo_backlash_rad=params.servo.play_rad)
    station = build_sim_diagram(params, Scenario(flaws=flaws), camera=False)
    simulator, context = make_simulator(station)
    port = station.port(ports.SERVO_COUNTS)
    codec = quantizer.codec
    q0 = params.home_q.copy()
    q0[3] = WRIST_UNLOADED_RAD
    tau = quantizer.holding_torque(q0)[0]
    assert abs(tau[3]) < 0.7 * params.servo.backlash_hold_nm < min(abs(tau[1]), abs(tau[2]))
    state = ServoState.at(codec.encode(params.home_q))
    moves = ([0, 0, 0, 0], [0, 2, -2, 3], [0, -1, 1, -2], [0, 1, 0, 2], [0, 0, 0, -1])
    counts = codec.encode(q0)
    wrist_play = []
    for move in moves:
        counts = counts + np.array(move, dtype=float)
        port.FixValue(context, counts)
        simulator.AdvanceTo(context.get_time() + SETTLE_S)
        q_true = station.true_arm_q(context)
        command = codec.decode(counts)
        z = np.zeros((1, 4))
        sag = quantizer.sag(command[None, :], z, z)[0]
        predicted = quantizer.settled(counts, sag, quantizer.holding_torque(q_true)[0], state)[0][0]
        np.testing.assert_allclose(q_true, predicted, atol=SETTLED_TOL_RAD)
        wrist_play.append(q_true[3] - (command[3] - sag[3]))
        state = state.after(counts)
    half = 0.5 * params.servo.play_rad
    assert max(wrist_play) > 0.9 * half and min(wrist_play) < -0.9 * half  # both sides shown
