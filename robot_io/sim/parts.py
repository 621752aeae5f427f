"""The packaged parts' simulated models, each added to the simulated world by its kind's
`simulated` hook (`pegbot.robot_io.part_kinds`): the hobby servos, the tracks, the D435i;
the bus servos, the omniwheel base and the UVC camera.

A hook takes the world being built (`SimBuild`: the builder, the finalized plant and what
the scenario draws) and returns the part's handle: an actuator bank with its `codec`, a
base, or a `SimCamera`. Each exports the station's ports of its role (`robot_io.sim.ports`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pydrake.systems.primitives import MatrixGain

from pegbot.models import RobotParams
from pegbot.models.scenario import Scenario
from pegbot.robot_io.sim import ports
from pegbot.robot_io.sim.actuators import OmniBase, ServoBank, TrackMotors


@dataclass
class SimBuild:
    """The simulated world as the parts are added to it: Drake's builder, the finalized
    plant, the arm's and the car's model instances, the robot as built, the scenario, the
    target board, the arm's start `q0` (rad), the ChArUco board (or None) and the camera's
    true mount `X_EC_true` on the tool."""

    builder: object
    plant: object
    scene_graph: object
    arm: object
    car: object
    params: RobotParams
    scenario: Scenario
    board: object
    q0: np.ndarray
    charuco: object = None
    X_EC_true: object = None


@dataclass
class SimCamera:
    """A simulated camera: its systems (freed by the station's `release`) and `source`, a
    callable (station, simulator, context) -> the frame source the station reads."""

    systems: tuple
    source: Callable


def _selector(plant, arm, params) -> np.ndarray:
    """(n, nx) matrix picking the arm's joint angles out of the plant's state."""
    S = np.zeros((len(params.joint_names), plant.num_multibody_states()))
    for j, name in enumerate(params.joint_names):
        S[j, plant.GetJointByName(name, arm).position_start()] = 1.0
    return S


def add_hobby_servos(world: SimBuild) -> ServoBank:
    """The servo bank (PCA9685 counts in, the arm's desired state out: each servo's
    position loop, slew, dead band and play; the board's oscillator off by the scenario's
    scale), wired to the plant and exported as the servo ports."""
    return _add_servo_bank(world, world.scenario.flaws.oscillator_scale)


def add_bus_servos(world: SimBuild) -> ServoBank:
    """The bus servos (encoder steps in, as the bus carries them a write's latency after
    each frame; each servo's P loop, slew, dead band and play), wired to the plant and
    exported as the servo ports."""
    return _add_servo_bank(world, 1.0)


def _add_servo_bank(world: SimBuild, oscillator_scale: float) -> ServoBank:
    b, plant, params, f = world.builder, world.plant, world.params, world.scenario.flaws
    servos = b.AddSystem(
        ServoBank(params, world.q0, world.scenario.joint_offsets, f.servo_backlash_rad, oscillator_scale)
    )
    servos.set_name("servos")
    b.Connect(servos.GetOutputPort("desired_state"), plant.get_desired_state_input_port(world.arm))
    arm_q = b.AddSystem(MatrixGain(_selector(plant, world.arm, params)))
    b.Connect(plant.get_state_output_port(), arm_q.get_input_port())
    b.Connect(arm_q.get_output_port(), servos.GetInputPort("arm_q"))
    b.ExportInput(servos.GetInputPort("servo_counts"), ports.SERVO_COUNTS)
    b.ExportOutput(servos.GetOutputPort("servo_command_echo"), ports.SERVO_COMMAND_ECHO)
    return servos


def add_tracks(world: SimBuild) -> TrackMotors:
    """The track motors (speed along the path in, m/s; first-order lag, dead zone, slip,
    drift), wired to the car's joints and exported as the base port."""
    return _add_base(world, TrackMotors, "track_motors")


def add_omni_base(world: SimBuild) -> OmniBase:
    """The omniwheel base (a twist in, (vx, vy) m/s and wz rad/s in the base's frame; each
    wheel's clamp, speed units, dead band and lag, the rollers' slip and a heading drift),
    wired to the base's planar joints and exported as the base port."""
    return _add_base(world, OmniBase, "omni_base")


def _add_base(world: SimBuild, cls, name: str):
    """The base system `cls` (params, start x, slip, drift) driving the car's planar joints."""
    b, f = world.builder, world.scenario.flaws
    base = b.AddSystem(cls(world.params, world.scenario.car_start_x, f.track_slip, f.heading_drift_rad_per_m))
    base.set_name(name)
    b.Connect(base.GetOutputPort("desired_state"), world.plant.get_desired_state_input_port(world.car))
    b.ExportInput(base.GetInputPort("base_velocity"), ports.BASE_VELOCITY)
    return base


def add_d435i(world: SimBuild) -> SimCamera:
    """The rendered RGB-D camera at `X_EC_true` on the tool with the D435i's effects
    (auto-exposure, blur, rolling shutter, stereo depth; with an ideal camera plain noise),
    exported as the colour and depth ports; read through `SimCameraSource`."""
    from pegbot.robot_io.sim.simulated import SimCameraSource, add_rgbd_camera

    systems = add_rgbd_camera(
        world.builder,
        world.plant,
        world.params.as_built,
        world.scenario,
        world.board,
        world.X_EC_true,
        world.charuco,
    )
    return SimCamera(systems, SimCameraSource)


def add_uvc_camera(world: SimBuild) -> SimCamera:
    """The rendered UVC camera at `X_EC_true` on the tool: a pinhole canvas wide enough for
    its lens, bent by the lens (the scenario's distortion), exposed, blurred and sheared,
    noisy and through MJPEG (with an ideal camera: the pinhole view and plain noise),
    exported as the colour port; read through `ColorOnlySource` (frames without depth)."""
    import dataclasses

    from pegbot.robot_io.sim.simulated import ColorOnlySource, RenderedCamera
    from pegbot.robot_io.sim.uvc import UvcEffects, render_margin_px, widened

    b, built, scenario = world.builder, world.params.as_built, world.scenario
    ideal = scenario.flaws.camera_ideal
    distortion = np.zeros(5) if ideal else np.asarray(scenario.lens_distortion, dtype=float)
    intr = built.camera.intrinsics
    margin = render_margin_px(intr, distortion)
    canvas = widened(intr, margin)
    drawn = dataclasses.replace(built, camera=dataclasses.replace(built.camera, intrinsics=canvas))
    rgb = b.AddSystem(
        RenderedCamera(drawn, scenario, world.board, world.X_EC_true, ideal_depth=True, charuco=world.charuco)
    )
    rgb.set_name("camera")
    b.Connect(world.plant.get_state_output_port(), rgb.GetInputPort("plant_state"))
    effects = b.AddSystem(
        UvcEffects(
            built.camera,
            canvas,
            distortion,
            margin,
            scenario.pixel_noise,
            scenario.seed,
            scenario.white_balance,
            ideal=ideal,
        )
    )
    b.Connect(rgb.GetOutputPort("color"), effects.GetInputPort("color_in"))
    b.Connect(rgb.GetOutputPort("velocity"), effects.GetInputPort("velocity"))
    b.ExportOutput(effects.GetOutputPort(ports.COLOR_IMAGE), ports.COLOR_IMAGE)
    return SimCamera((rgb, effects), ColorOnlySource)
