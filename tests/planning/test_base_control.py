"""The car's nudges: the motors' model of a pulse, checked against the simulated tracks."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from pegbot.planning.base_control import nudge_for, pulse_travel_m
from pegbot.robot_io.sim.actuators import TrackMotors

FRAME_S = 1 / 30
TRAVEL_RTOL = 0.02  # the simulated tracks integrate at 2 ms steps: a frame is 16.7 of them


def simulated_travel_m(params, speed_m_s, duration_s):
    """How far the simulated tracks (no slip) roll the car for `speed_m_s` held `duration_s`."""
    builder = DiagramBuilder()
    tracks = builder.AddSystem(TrackMotors(params, 0.0))
    source = builder.AddSystem(ConstantVectorSource([speed_m_s]))
    builder.Connect(source.get_output_port(), tracks.GetInputPort("base_velocity"))
    diagram = builder.Build()
    sim = Simulator(diagram)
    context = sim.get_mutable_context()
    sim.AdvanceTo(duration_s)
    source_context = source.GetMyMutableContextFromRoot(context)
    source.get_mutable_source_value(source_context).SetFromVector([0.0])
    sim.AdvanceTo(duration_s + 1.0)  # coasted to rest
    return float(tracks.get_output_port().Eval(tracks.GetMyContextFromRoot(context))[0])


@pytest.mark.parametrize("speed", [0.03, 0.07, -0.12])
def test_a_pulse_rolls_the_car_as_the_simulated_tracks_do(params, speed):
    model = pulse_travel_m(speed, FRAME_S, params.motors)
    sim = simulated_travel_m(params, speed, FRAME_S)
    assert np.sign(model) == np.sign(speed)
    assert model == pytest.approx(sim, rel=TRAVEL_RTOL)


def test_a_command_inside_the_dead_zone_rolls_nothing(params):
    assert pulse_travel_m(0.5 * params.motors.dead_zone_m_s, FRAME_S, params.motors) == 0.0


def test_a_nudge_rolls_the_distance_asked_within_the_speeds_allowed(params):
    m, spec = params.motors, params.base_control
    smallest = pulse_travel_m(spec.min_speed_m_s, FRAME_S, m)
    largest = pulse_travel_m(spec.max_speed_m_s, FRAME_S, m)
    for distance in np.linspace(-2 * largest, 2 * largest, 41):
        n = nudge_for(float(distance), FRAME_S, m, spec)
        assert spec.min_speed_m_s - 1e-12 <= abs(n.speed_m_s) <= spec.max_speed_m_s + 1e-12
        assert n.expected_m == pytest.approx(pulse_travel_m(n.speed_m_s, FRAME_S, m))
        if smallest <= abs(distance) <= largest:
            assert n.expected_m == pytest.approx(distance, abs=1e-12)
        elif abs(distance) < smallest and distance != 0:
            assert n.expected_m == pytest.approx(np.sign(distance) * smallest)
