"""LeKiwi's simulated parts against closed forms: the STS3215's P loop (a held joint droops
by its gravity torque over the loop's stiffness), the omniwheel base (a twist's inverse and
forward kinematics, its dead band and slip), the UVC camera's lens (cv2.projectPoints) and
MJPEG."""

from dataclasses import replace

import cv2
import numpy as np
import pytest

from pegbot.models.plant import build_arm_plant
from pegbot.models.robot_folders import load_robot
from pegbot.models.scenario import Flaws, Scenario
from pegbot.robot_io.sim import ports
from pegbot.robot_io.sim.simulated import build_sim_diagram, make_simulator
from pegbot.robot_io.sim.uvc import LensDistortion, mjpeg, render_margin_px, widened

DROOP_TOL_RAD = 2e-4  # the loop's settling and a step's quantisation, well under a droop
VELOCITY_TOL = 0.01  # relative: the wheels' speed units and the joints' PD tracking
LENS_TOL_PX = 0.05


@pytest.fixture(scope="module")
def lekiwi():
    return load_robot("lekiwi")


def test_a_held_joint_droops_by_its_gravity_torque_over_the_loops_stiffness(lekiwi):
    """The arm held level ahead (the shoulder carrying the whole arm): each joint's true
    angle below the commanded one by the torque that holds it (Drake's gravity) over
    servo.stiffness_nm_per_rad, the droop a plan foresees."""
    station = build_sim_diagram(lekiwi, Scenario(flaws=Flaws.ideal()), camera=False)
    q = np.array([0.0, 0.4, -0.3, -0.1])
    sim, ctx = make_simulator(station, q)
    station.port(ports.SERVO_COUNTS).FixValue(ctx, station.servos.codec.encode(q))
    sim.AdvanceTo(2.0)
    echo = station.port(ports.SERVO_COMMAND_ECHO).Eval(ctx)
    arm = build_arm_plant(lekiwi)
    arm_ctx = arm.plant.CreateDefaultContext()
    arm.plant.SetPositions(arm_ctx, station.true_arm_q(ctx))
    hold = -arm.plant.CalcGravityGeneralizedForces(arm_ctx)  # N m each servo applies
    droop = hold / lekiwi.servo.stiffness_nm_per_rad
    assert abs(droop[1]) > 0.01  # the shoulder's: some 5 mm at the peg
    np.testing.assert_allclose(echo - station.true_arm_q(ctx), droop, atol=DROOP_TOL_RAD)


def _base_twist(station, ctx) -> np.ndarray:
    """The base's twist in its own frame (vx, vy m/s, wz rad/s) from the plant's state."""
    plant = station.plant
    pc = plant.GetMyContextFromRoot(ctx)
    i = station.car_q_index
    x, v = plant.GetPositions(pc)[i : i + 3], plant.GetVelocities(pc)[i : i + 3]
    c, s = np.cos(x[2]), np.sin(x[2])
    return np.array([c * v[0] + s * v[1], -s * v[0] + c * v[1], v[2]])


@pytest.mark.parametrize("slip", [0.0, 0.1])
def test_the_base_takes_a_twist_sideways_and_turning_less_its_slip(lekiwi, slip):
    flaws = replace(Flaws.ideal(), track_slip=slip)
    station = build_sim_diagram(lekiwi, Scenario(flaws=flaws), camera=False)
    sim, ctx = make_simulator(station)
    twist = np.array([0.05, -0.08, 0.3])
    station.port(ports.BASE_VELOCITY).FixValue(ctx, twist)
    sim.AdvanceTo(1.0)  # twelve of the wheels' lags
    np.testing.assert_allclose(_base_twist(station, ctx), twist * (1 - slip), rtol=VELOCITY_TOL, atol=1e-4)


def test_a_twist_inside_the_wheels_dead_band_does_not_move_the_base(lekiwi):
    station = build_sim_diagram(lekiwi, Scenario(flaws=Flaws.ideal()), camera=False)
    sim, ctx = make_simulator(station)
    o = lekiwi.omni
    slow = 0.5 * o.wheel_dead_band_rad_s * o.wheel_radius_m  # every wheel's rim under it
    station.port(ports.BASE_VELOCITY).FixValue(ctx, [slow, 0.0, 0.0])
    sim.AdvanceTo(1.0)
    assert np.abs(_base_twist(station, ctx)).max() < 1e-6
    assert (station.motors.wheel_commands([slow, 0.0, 0.0]) == 0).all()


def test_the_lens_puts_each_ray_where_opencv_projects_it(lekiwi, rng):
    intr = lekiwi.camera.intrinsics
    D = np.array(Scenario().lens_distortion)
    margin = render_margin_px(intr, D)
    canvas_intr = widened(intr, margin)
    lens = LensDistortion(intr, D, margin)
    for _ in range(20):
        ray = np.array([*rng.uniform(-0.6, 0.6, 2), 1.0])
        p_pin = canvas_intr.project(ray)
        canvas = np.zeros((canvas_intr.height, canvas_intr.width), np.float32)
        cv2.circle(canvas, tuple(np.rint(p_pin * 16).astype(int)), 48, 1.0, -1, cv2.LINE_AA, shift=4)
        img = lens(canvas)
        if img.sum() < 1.0:
            continue  # out of the distorted view
        v, u = np.mgrid[0 : img.shape[0], 0 : img.shape[1]]
        seen = np.array([(u * img).sum(), (v * img).sum()]) / img.sum()
        expect = cv2.projectPoints(ray[None, :], np.zeros(3), np.zeros(3), intr.K, D)[0][0, 0]
        assert np.linalg.norm(seen - expect) < 3 * LENS_TOL_PX + 0.25, (seen, expect)


def test_mjpeg_leaves_blocks_but_not_the_picture(rng):
    img = cv2.GaussianBlur(rng.uniform(0, 255, (96, 128, 3)).astype(np.uint8), (0, 0), 3)
    out = mjpeg(img)
    diff = np.abs(out.astype(int) - img.astype(int))
    assert diff.max() > 0 and diff.mean() < 3.0


RECTIFY_TOL_PX = 0.3  # the target's centre, rectified against the pinhole view's


def test_a_lenss_frames_rectified_are_the_pinhole_view(lekiwi):
    """A board seen through the UVC lens (the simulator's remap), rectified with the same
    coefficients (robot_io.rectify): the target where the pinhole camera sees it; left bent, some
    pixels off (its centre 120 px out: the lens pulls it 3% in)."""
    from pegbot.models.board import load_board
    from pegbot.perception.synthetic import ViewOptions, look_at_board, render_view
    from pegbot.perception.target import TargetDetector
    from pegbot.robot_io.rectify import Rectifier

    intr, board, det = lekiwi.camera.intrinsics, load_board(), TargetDetector()
    D = np.array(Scenario().lens_distortion)
    margin = render_margin_px(intr, D)
    lens, canvas = LensDistortion(intr, D, margin), widened(intr, margin)
    X = look_at_board(0.18, 0.1, 0.3, np.array([0.05, 0.03]))
    pinhole = det.detect(render_view(intr, board, X, ViewOptions(supersample=2)).color).target
    bent = lens(render_view(canvas, board, X, ViewOptions(supersample=2)).color)
    rectified = det.detect(Rectifier(intr, D)(bent)).target
    assert np.linalg.norm(rectified.uv - pinhole.uv) < RECTIFY_TOL_PX
    assert np.linalg.norm(det.detect(bent).target.uv - pinhole.uv) > 10 * RECTIFY_TOL_PX
    same = np.zeros((4, 4, 3), np.uint8)
    assert Rectifier(intr, np.zeros(5))(same) is same  # no lens to take out: no copy


def test_bus_servos_read_the_drooped_joint_and_hobby_servos_nothing(lekiwi, params):
    """The STS3215s' present position: the true joint, its horn's calibration error taken
    off, to a whole encoder step, the droop in it (the commanded angle is not); the MG996Rs
    on PWM report none."""
    from pegbot.robot_io.sim.simulated import SimulatedStation

    offsets = (0.01, -0.02, 0.015, 0.0)
    station = SimulatedStation(lekiwi, Scenario.kind(flaws=Flaws.ideal(), joint_offsets=offsets))
    station.wait(1.5)
    plant = station.world.plant
    true = plant.GetPositions(plant.GetMyContextFromRoot(station.context))[station.world.arm_q_indices]
    read = station.joint_positions()
    step = 2 * np.pi / lekiwi.bus.steps_per_turn
    assert np.all(np.abs(read - (true - np.array(offsets))) <= 0.5 * step + 1e-12)
    assert np.max(np.abs(read - station.servo_echo())) > 10 * step  # the droop, seen
    station.close()
    tracked = SimulatedStation(params, Scenario.kind(flaws=Flaws.ideal()))
    assert tracked.joint_positions() is None
    tracked.close()
