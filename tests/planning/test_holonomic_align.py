"""A holonomic base's alignment (planning.base_control): where it must bring the arm's yaw
axis, and the twist that takes it there, against the path-bound base's law."""

import math

import numpy as np
import pytest

from pegbot.models.robot_folders import load_robot
from pegbot.planning.base_control import (
    BaseController,
    along_path_offset,
    base_offsets,
    holonomic_goal_B,
)

TOL_M = 1e-12


@pytest.fixture(scope="module")
def lekiwi():
    return load_robot("lekiwi")


def test_the_goal_is_on_the_holes_axis_its_distance_out(rng):
    for _ in range(50):
        yaw = rng.uniform(-0.3, 0.3)
        axis = np.array([math.sin(yaw), -math.cos(yaw), rng.uniform(-0.1, 0.1)])
        axis /= np.linalg.norm(axis)
        mouth = np.array([rng.uniform(-0.2, 0.2), rng.uniform(-0.45, -0.25), rng.uniform(0.05, 0.15)])
        d = rng.uniform(0.3, 0.4)
        g = holonomic_goal_B(mouth, axis, d)
        out = mouth[:2] - g
        assert np.linalg.norm(out) == pytest.approx(d, abs=TOL_M)  # its distance from the mouth
        assert abs(out[0] * axis[1] - out[1] * axis[0]) < TOL_M  # along the axis, made level
        assert out @ axis[:2] > 0  # on the near side of the board


def test_a_path_bound_base_keeps_its_offset_and_no_sideways(params):
    mouth, axis = np.array([0.05, -0.25, 0.1]), np.array([0.1, -0.99, 0.0])
    assert base_offsets(mouth, axis, params.base_control) == (along_path_offset(mouth, axis), 0.0)


def test_the_twist_points_along_the_offsets_at_the_1d_laws_speed(lekiwi):
    spec = lekiwi.base_control
    for off, side in ((0.05, -0.02), (-0.004, 0.003), (0.3, 0.2)):
        cmd = BaseController(spec).command(off, 0.0, side)
        e = math.hypot(off, side)
        speed = BaseController(spec).command(e, 0.0).v
        assert cmd.mode == "align" and cmd.v[2] == 0.0
        assert np.linalg.norm(cmd.v) == pytest.approx(speed, rel=1e-12)
        assert cmd.v[0] * side - cmd.v[1] * off == pytest.approx(0.0, abs=TOL_M)  # parallel
        assert cmd.v[:2] @ [off, side] > 0


def test_inside_the_dead_band_either_way_the_base_stops(lekiwi):
    db = lekiwi.base_control.dead_band_m
    cmd = BaseController(lekiwi.base_control).command(0.6 * db, 0.0, -0.6 * db)
    assert cmd.mode == "stopped" and cmd.v == 0.0


TRAVEL_RTOL = 0.03  # the wheels' 2 ms steps and whole speed units over a frame's pulse


def simulated_travel_m(params, speed_m_s, duration_s):
    """How far the simulated omniwheel base (no slip) rolls ahead for `speed_m_s` held
    `duration_s` (s), then coasted to rest."""
    from pydrake.systems.analysis import Simulator
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource

    from pegbot.robot_io.sim.actuators import OmniBase

    builder = DiagramBuilder()
    base = builder.AddSystem(OmniBase(params, 0.0))
    source = builder.AddSystem(ConstantVectorSource([speed_m_s, 0.0, 0.0]))
    builder.Connect(source.get_output_port(), base.GetInputPort("base_velocity"))
    sim = Simulator(builder.Build())
    context = sim.get_mutable_context()
    sim.AdvanceTo(duration_s)
    source.get_mutable_source_value(source.GetMyMutableContextFromRoot(context)).SetFromVector([0.0] * 3)
    sim.AdvanceTo(duration_s + 1.0)
    return float(base.get_output_port().Eval(base.GetMyContextFromRoot(context))[0])


@pytest.mark.parametrize("speed", [0.02, 0.05, -0.08])
@pytest.mark.parametrize("duration", [1 / 30, 0.2])
def test_a_nudge_rolls_the_omniwheel_base_as_its_lag_foresees(lekiwi, speed, duration):
    from pegbot.planning.base_control import omni_path_lag, pulse_travel_m

    foreseen = pulse_travel_m(speed, duration, omni_path_lag(lekiwi.omni))
    assert simulated_travel_m(lekiwi, speed, duration) == pytest.approx(foreseen, rel=TRAVEL_RTOL)


def test_below_the_wheels_dead_band_the_base_stays(lekiwi):
    from pegbot.planning.base_control import omni_path_lag, pulse_travel_m

    lag = omni_path_lag(lekiwi.omni)
    slow = 0.9 * lag.dead_zone_m_s
    assert pulse_travel_m(slow, 0.5, lag) == 0.0 and simulated_travel_m(lekiwi, slow, 0.5) == 0.0
