"""The simulated station: scenario files, servos, motors, and the rendered camera."""

import gc
import os
import weakref
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from pegbot.models import ParameterError
from pegbot.models.drake_compat import frees_python_systems
from pegbot.models.scenario import Flaws, Scenario, TargetPlacement, load_scenario, scenario_to_toml
from pegbot.perception.geometry import estimate_hole, to_base
from pegbot.perception.target import TargetDetector
from pegbot.robot_io.sim import ports
from pegbot.robot_io.sim.simulated import SimCameraSource, build_sim_diagram, make_simulator

UV_TOL_PX = 1.0
HOLE_TOL_M = 0.003


def test_scenario_round_trip(tmp_path):
    empty = tmp_path / "empty.toml"
    empty.write_text("")
    assert load_scenario(empty).with_changes(file=None) == Scenario()
    s = Scenario(
        seed=7,
        target=TargetPlacement(x=1.2, lateral=0.23, height=0.2, yaw=-0.1),
        car_start_x=0.1,
        depth_noise_m=0.002,
        pixel_noise=3.0,
        joint_offsets=(0.01, -0.02, 0.0, 0.03),
        camera_offset=(0.001, 0.0, -0.002),
    )
    path = tmp_path / "s.toml"
    path.write_text(scenario_to_toml(s))
    assert load_scenario(path).with_changes(file=None) == s
    partial = tmp_path / "partial.toml"
    partial.write_text("[target]\nx = 0.5\n")
    loaded = load_scenario(partial)
    assert loaded.target.x == 0.5 and loaded.target.lateral == Scenario().target.lateral


@pytest.mark.parametrize(
    "text, key",
    [
        ("[target]\nwidth = 1\n", "target.width"),
        ("speed = 3\n", "speed"),
        ("[calibration_error]\njoint_offsets = [0, 0]\n", "calibration_error.joint_offsets"),
        ("[camera]\npixel_noise = -1\n", "camera.pixel_noise"),
        ("seed = 1.5\n", "seed"),
    ],
)
def test_scenario_errors_name_the_key(tmp_path, text, key):
    path = tmp_path / "bad.toml"
    path.write_text(text)
    with pytest.raises(ParameterError) as info:
        load_scenario(path)
    assert info.value.key == key and info.value.file == path


def test_the_hole_frame():
    s = Scenario(target=TargetPlacement(x=0.5, lateral=0.25, height=0.15, yaw=0.1), car_start_x=0.2)
    X = s.X_WH()
    np.testing.assert_allclose(X[:3, 3], [0.7, -0.25, 0.15])
    np.testing.assert_allclose(X[:3, 2], [np.sin(0.1), -np.cos(0.1), 0.0], atol=1e-12)
    np.testing.assert_allclose(X[:3, :3].T @ X[:3, :3], np.eye(3), atol=1e-12)


def test_held_servo_command_within_quantisation(params, rng):
    station = build_sim_diagram(params, Scenario(flaws=Flaws.ideal()), camera=False)
    sim, ctx = make_simulator(station)
    half_count = (
        0.5 * params.pca9685.tick_s * 1e6 / np.array([abs(c.us_per_rad) for c in params.calibrations])
    )
    for _ in range(3):
        q = rng.uniform(params.limits.lower + 0.3, params.limits.upper - 0.3)
        q[1] = rng.uniform(1.0, 2.4)  # keep the arm above the car
        station.port(ports.SERVO_COUNTS).FixValue(ctx, station.servos.codec.encode(q))
        sim.AdvanceTo(ctx.get_time() + 1.5)
        echo = station.port(ports.SERVO_COMMAND_ECHO).Eval(ctx)
        assert np.all(np.abs(echo - q) <= half_count + 1e-12)
        sag = 0.7 / params.servo.stiffness_nm_per_rad  # gravity torque / servo stiffness
        dead_band = params.servo.dead_band_us / np.array([abs(c.us_per_rad) for c in params.calibrations])
        assert np.all(np.abs(station.true_arm_q(ctx) - echo) <= sag + 0.5 * dead_band)


def test_calibration_error_reaches_the_robot_not_the_echo(params):
    offsets = (0.0, 0.02, -0.01, 0.0)
    station = build_sim_diagram(params, Scenario(joint_offsets=offsets, flaws=Flaws.ideal()), camera=False)
    sim, ctx = make_simulator(station)
    sim.AdvanceTo(1.0)
    echo = station.port(ports.SERVO_COMMAND_ECHO).Eval(ctx)
    np.testing.assert_allclose(station.true_arm_q(ctx) - echo, offsets, atol=4e-3)


def test_track_motors_lag_dead_zone_and_saturation(params):
    station = build_sim_diagram(params, Scenario(car_start_x=-1.0, flaws=Flaws.ideal()), camera=False)
    sim, ctx = make_simulator(station)
    v = station.port(ports.BASE_VELOCITY)
    v.FixValue(ctx, [0.01])  # inside the dead zone
    sim.AdvanceTo(1.0)
    assert abs(station.true_car_x(ctx) + 1.0) < 1e-4
    v.FixValue(ctx, [2.0])  # saturates
    x0 = station.true_car_x(ctx)
    sim.AdvanceTo(3.0)
    tau = params.motors.time_constant_s
    expect = params.motors.max_speed_m_s * (2.0 - tau * (1 - np.exp(-2.0 / tau)))
    assert station.true_car_x(ctx) - x0 == pytest.approx(expect, rel=0.02)
    v.FixValue(ctx, [-0.1])
    sim.AdvanceTo(5.0)
    speed = station.plant.GetVelocities(station.plant.GetMyContextFromRoot(ctx))[station.car_q_index]
    assert speed == pytest.approx(-0.1, abs=0.005)


def _settle(station, sim, ctx, q, t=1.0):
    station.port(ports.SERVO_COUNTS).FixValue(ctx, station.servos.codec.encode(q))
    sim.AdvanceTo(ctx.get_time() + t)
    return station.true_arm_q(ctx)


def test_backlash_hysteresis_where_gravity_does_not_load_the_joint(params):
    play = 0.02
    flaws = replace(Flaws.ideal(), servo_backlash_rad=play)
    station = build_sim_diagram(params, Scenario(flaws=flaws), camera=False)
    sim, ctx = make_simulator(station)
    q = np.array([-1.2, 1.9, -1.8, 0.1])
    step = np.array([0.15, 0.15, 0.0, 0.0])
    _settle(station, sim, ctx, q - step)
    from_below = _settle(station, sim, ctx, q)
    _settle(station, sim, ctx, q + step)
    from_above = _settle(station, sim, ctx, q)
    # the yaw (no gravity load) stops half the play short on the side it came from
    assert from_above[0] - from_below[0] == pytest.approx(play, abs=2e-3)
    # the shoulder hangs on the side gravity presses it to, whichever way it came
    tau = station.servos.holding_torque(from_below)
    assert abs(tau[1]) > 0.1
    assert from_above[1] == pytest.approx(from_below[1], abs=1e-3)
    ideal = build_sim_diagram(params, Scenario(flaws=Flaws.ideal()), camera=False)
    sim_i, ctx_i = make_simulator(ideal)
    no_play = _settle(ideal, sim_i, ctx_i, q)
    assert from_below[1] - no_play[1] == pytest.approx(-np.sign(tau[1]) * play / 2, abs=1e-3)


def test_a_fast_oscillator_shortens_every_pulse_by_its_scale(params):
    scale = 1.02
    station = build_sim_diagram(
        params, Scenario(flaws=replace(Flaws.ideal(), oscillator_scale=scale)), camera=False
    )
    sim, ctx = make_simulator(station)
    q = np.array([-1.2, 1.9, -1.8, 0.1])
    got = _settle(station, sim, ctx, q, 1.5)
    codec = station.servos.codec
    tick_us = params.pca9685.tick_s * 1e6
    for j, cal in enumerate(params.calibrations):
        pulse_us = codec.encode(q)[j] * tick_us / scale  # what the servo really receives
        (p0, p1), (h0, h1) = cal.pulse_us, cal.horn_angle_rad
        want = (h0 + (pulse_us - p0) * (h1 - h0) / (p1 - p0) - cal.joint_zero_horn_rad) / cal.direction
        assert got[j] == pytest.approx(want, abs=0.004)  # sag and dead band


def test_slipping_tracks_lose_travel_and_drift_in_heading(params):
    slip, drift = 0.1, 0.05
    flaws = replace(Flaws.ideal(), track_slip=slip, heading_drift_rad_per_m=drift)
    station = build_sim_diagram(params, Scenario(flaws=flaws), camera=False)
    sim, ctx = make_simulator(station)
    station.port(ports.BASE_VELOCITY).FixValue(ctx, [0.2])
    sim.AdvanceTo(4.0)
    tau = params.motors.time_constant_s
    travel = 0.2 * (1 - slip) * (4.0 - tau * (1 - np.exp(-4.0 / tau)))
    X_WB = station.X_WB(ctx)
    heading = np.arctan2(X_WB[1, 0], X_WB[0, 0])
    assert heading == pytest.approx(drift * travel, rel=0.03)
    # along an arc of curvature `drift`: chord from the start
    chord = 2 * np.sin(drift * travel / 2) / drift
    assert np.hypot(X_WB[0, 3], X_WB[1, 3]) == pytest.approx(chord, rel=0.02)


@pytest.mark.slow
def test_camera_sees_the_rings_where_the_pinhole_model_puts_them(params, kin):
    intr = params.camera.intrinsics
    detector = TargetDetector()
    for target in (
        TargetPlacement(x=0.0, lateral=0.25, height=0.16),
        TargetPlacement(x=0.015, lateral=0.27, height=0.13, yaw=0.15),
        TargetPlacement(x=-0.01, lateral=0.22, height=0.19, yaw=-0.12),
    ):
        # the D435i as it is; the arm as its model says (this checks the camera's chain)
        scenario = Scenario(target=target, flaws=replace(Flaws.ideal(), camera_ideal=False))
        station = build_sim_diagram(params, scenario)
        sim, ctx = make_simulator(station)
        frame = SimCameraSource(station, sim, ctx).read()
        sim.AdvanceTo(0.5)
        frame = SimCameraSource(station, sim, ctx).frame()
        det = detector.detect(frame.color)
        assert det.found
        X_CW = np.linalg.inv(station.X_WC_true(ctx))
        uv = intr.project((X_CW @ np.append(scenario.p_WH(), 1.0))[:3])
        assert np.linalg.norm(det.target.uv - uv) < UV_TOL_PX
        # render -> detect -> back-project -> base frame, with the model's q (what the
        # servos were told), lands on the true hole
        hole = estimate_hole(det.target, frame.depth_m, intr)
        q_model = station.port(ports.SERVO_COMMAND_ECHO).Eval(ctx)
        p_B, n_B = to_base(hole.p_C, hole.n_C, kin.fk(q_model), params.camera.X_EC)
        p_W = (station.X_WB(ctx) @ np.append(p_B, 1.0))[:3]
        assert np.linalg.norm(p_W - scenario.p_WH()) < HOLE_TOL_M
        assert np.degrees(np.arccos(np.clip(n_B @ scenario.axis_W(), -1, 1))) < 2.0
        assert np.all(frame.depth_m >= 0)


def test_the_simulated_station_is_a_station_and_keeps_the_truth_out(params):
    from pegbot.models.scenario import Scenario
    from pegbot.robot_io.sim.simulated import SimulatedStation
    from pegbot.robot_io.station import Station

    scenario = Scenario()
    station = SimulatedStation(params, scenario)
    assert isinstance(station, Station)
    t0 = station.time()
    station.command_servos(params.home_q)
    station.wait(0.1)
    assert abs(station.time() - t0 - 0.1) < 1e-9
    frame = station.read_frame()
    assert frame.color.shape == (params.camera.intrinsics.height, params.camera.intrinsics.width, 3)
    depth = frame.depth_m
    valid = depth[depth > 0]
    noise = 6 * scenario.depth_noise_m  # the noise is added to depths inside the range
    assert valid.min() >= params.camera.depth_min_m - noise
    assert valid.max() <= params.camera.depth_max_m + noise
    assert not any(hasattr(station, name) for name in ("contacts", "tool_tip_in_H"))


def _rss_mb() -> float:
    """This process's resident memory now (MiB)."""
    return int(Path("/proc/self/statm").read_text().split()[1]) * os.sysconf("SC_PAGE_SIZE") / 2**20


# A station's camera (its private world, render engine and noise banks) is some 60 MB;
# pydrake 1.51 keeps every diagram holding Python systems (RobotLocomotion/drake#23161),
# so a station left open stays whole in the process. Closed and collected, 3.5 MB of it
# stays with pydrake 1.51 and 0.1 MB with 1.58 (measured after three first stations).
CLOSED_STATION_GROWTH_MB = 20.0
FIRST_STATIONS = 3  # the renderer's and the allocator's first-use costs: 130, 55, 15-19 MB


def test_a_closed_station_frees_its_camera_and_says_so_when_read(params):
    from pegbot.robot_io.exceptions import StationClosedError
    from pegbot.robot_io.sim.simulated import SimulatedStation

    def one_station():
        station = SimulatedStation(params, Scenario())
        frame = station.read_frame()
        assert frame.depth_m is not None
        station.close()
        return station

    # the cyclic collector frees a closed station in its own time (RSS then grows by 20 MB
    # a station for a while, then not at all): collected at once, each keeps what it keeps
    for _ in range(FIRST_STATIONS):
        one_station()
        gc.collect()
    before, n = _rss_mb(), 6
    for _ in range(n):
        station = one_station()
        gc.collect()
    growth = (_rss_mb() - before) / n
    assert growth < CLOSED_STATION_GROWTH_MB, f"{growth:.1f} MB a closed station"
    station.wait(0.05)  # a closed station still steps
    with pytest.raises(StationClosedError, match="closed"):
        station.read_frame()


# A dropped station that Drake frees, collected before the next one is built (as the
# evaluation does: `free_stations`), leaves only what the allocator keeps for reuse: under
# a megabyte a station once the first few have filled its pools (measured on 1.58: 0.0-0.6
# MB, against 63-72 MB a station that is never freed; uncollected, 34 MB a station).
DROPPED_STATION_GROWTH_MB = 3.0
WARM_STATIONS, MEASURED_STATIONS = 6, 8


@pytest.mark.slow
def test_dropped_stations_are_freed_exactly_where_the_drake_probe_says(params):
    """The evaluation's batching is decided by `frees_python_systems`; this checks that
    decision on the station itself, in one process: on a Drake that frees, building and
    dropping stations does not grow the process; on one that does not (1.51), the
    station's systems are still alive after it is dropped."""
    from pegbot.robot_io.sim.simulated import SimulatedStation

    def one_station() -> list[weakref.ref]:
        station = SimulatedStation(params, Scenario())
        assert station.read_frame().depth_m is not None  # both images rendered
        st = station.world
        return [weakref.ref(s) for s in (st.servos, st.motors, *st.camera_systems)]

    refs = one_station()
    gc.collect()
    if not frees_python_systems():
        assert all(r() is not None for r in refs), "the probe says this Drake keeps dropped systems"
        return
    assert all(r() is None for r in refs), [r() for r in refs]
    for _ in range(WARM_STATIONS):
        one_station()
        gc.collect()
    before = _rss_mb()
    for _ in range(MEASURED_STATIONS):
        one_station()
        gc.collect()
    growth = (_rss_mb() - before) / MEASURED_STATIONS
    assert growth < DROPPED_STATION_GROWTH_MB, f"{growth:.1f} MB a dropped station"
