"""The simulated station: the car, the arm and the target board in one Drake diagram, with
the camera rendered by OpenGL or VTK (`render.py`; `build_sim_diagram`, ports named in
`robot_io.sim.ports`), and `SimulatedStation`, that diagram behind the station interface
(`robot_io.station`).

The car rides planar joints (x, y along W, its heading about z); the arm's joints are PD-controlled
actuators (stiffness and damping from robot.toml, torque clamped at the servo's stall
torque) following the ServoBank's setpoints; the scenario's calibration errors (joint
offsets, camera mount offset and rotation) are applied here and nowhere in the models that
planning and perception use. With a calibrated `params`, the world is built from
`params.as_built` (robot.toml as drawn) and only the host's side (the servo codec that
turns commands into counts) uses the calibration.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import cv2
import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import (
    Box,
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    LightParameter,
    Meshcat,
    MeshcatVisualizer,
    MeshcatVisualizerParams,
    RenderCameraCore,
    Rgba,
    Role,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction, DiscreteContactApproximation
from pydrake.multibody.tree import PdControllerGains, PrismaticJoint, RevoluteJoint, SpatialInertia
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from pydrake.systems.sensors import CameraInfo, ImageDepth32F, ImageRgba8U, RgbdSensor

from pegbot.models import RobotParams
from pegbot.models.board import BOARD_RGBA, BoardSpec, add_board, load_board
from pegbot.models.charuco import X_HK, CharucoSpec, add_charuco
from pegbot.models.clutter import add_clutter
from pegbot.models.depth import z16_counts, z16_depth_m
from pegbot.models.drake_compat import weak_calc
from pegbot.models.plant import X_from_matrix, add_arm, exclude_arm_self_collisions
from pegbot.models.room import Room
from pegbot.models.scenario import Scenario
from pegbot.robot_io.exceptions import StationClosedError
from pegbot.robot_io.parts import resolve, robot_parts
from pegbot.robot_io.sim import ports
from pegbot.robot_io.sim.actuators import OmniBase, ServoBank, TrackMotors
from pegbot.robot_io.sim.d435 import ColorSensor
from pegbot.robot_io.sim.d435_kernel import DepthStream
from pegbot.robot_io.sim.glare import add_highlights
from pegbot.robot_io.sim.parts import SimBuild
from pegbot.robot_io.sim.render import make_render_engine, renderer
from pegbot.robot_io.station import CommandEcho, Frame

TIME_STEP_S = 2e-3
FLOOR_TOP_M = -0.001  # just below the tracks, so that the car glides on its joint
CAR_GAINS = (4000.0, 400.0)  # N/m, N s/m: the car follows its motor model closely


class CameraNoise(LeafSystem):
    """The ideal camera (Flaws.camera_ideal, for unit tests): adds pixel noise (grey levels)
    and constant depth noise (m) to the rendered images, and sets depth to 0 where there is
    no return (nothing within the sensor's range). The noise comes from a bank of seeded
    frames, picked by the frame's time: deterministic, and cheap enough for 30 Hz."""

    BANK = 8

    def __init__(
        self,
        width: int,
        height: int,
        pixel_noise: float,
        depth_noise_m: float,
        depth_range,
        seed: int,
        frame_rate_hz: float,
    ):
        super().__init__()
        self.depth_min, self.depth_max = depth_range
        self.frame_rate_hz = frame_rate_hz
        rng = np.random.default_rng(seed)
        self._pix = None
        if pixel_noise > 0:
            n = rng.standard_normal((self.BANK, height, width, 4), dtype=np.float32) * pixel_noise
            n = np.rint(n).clip(-255, 255)
            n[..., 3] = 0  # alpha stays opaque
            self._pix = (np.maximum(n, 0).astype(np.uint8), np.maximum(-n, 0).astype(np.uint8))
        self._dep = (
            rng.standard_normal((self.BANK, height, width), dtype=np.float32) * np.float32(depth_noise_m)
            if depth_noise_m > 0
            else None
        )
        self._color = self.DeclareAbstractInputPort("color_in", Value(ImageRgba8U(width, height)))
        self._depth = self.DeclareAbstractInputPort("depth_in", Value(ImageDepth32F(width, height)))
        self.DeclareAbstractOutputPort(
            ports.COLOR_IMAGE, lambda: Value(ImageRgba8U(width, height)), weak_calc(self._out_color)
        )
        self.DeclareAbstractOutputPort(
            ports.DEPTH_IMAGE, lambda: Value(ImageDepth32F(width, height)), weak_calc(self._out_depth)
        )

    def _k(self, context) -> int:
        return int(round(context.get_time() * self.frame_rate_hz)) % self.BANK

    def release(self) -> None:
        """Free the noise banks (see SimDiagram.release)."""
        self._pix = self._dep = None

    def _out_color(self, context, output):
        img = self._color.Eval(context).data
        out = output.get_mutable_value().mutable_data
        if self._pix is None:
            out[:] = img
            return
        k = self._k(context)
        cv2.subtract(cv2.add(img, self._pix[0][k]), self._pix[1][k], dst=out)

    def _out_depth(self, context, output):
        d = self._depth.Eval(context).data[..., 0]
        valid = np.isfinite(d) & (d >= self.depth_min) & (d <= self.depth_max)
        if self._dep is not None:
            d = d + self._dep[self._k(context)]
        output.get_mutable_value().mutable_data[..., 0] = np.where(valid, d, 0.0)


@dataclass
class SimDiagram:
    """The built diagram and handles to what controllers and tests need."""

    diagram: object
    plant: object
    scene_graph: object
    servos: ServoBank
    motors: TrackMotors | OmniBase  # the base
    params: RobotParams
    scenario: Scenario
    board: BoardSpec
    meshcat: Meshcat | None
    visualizer: object | None
    arm_q_indices: np.ndarray
    car_q_index: int
    X_EC_true: RigidTransform
    camera_systems: tuple = ()
    camera: object = None  # the camera part's SimCamera (robot_io.sim.parts), None without one

    def release(self) -> None:
        """Free what the camera holds (its private world and render engine, its noise banks:
        some 60 MB). pydrake 1.51 never frees a diagram that holds Python systems
        (RobotLocomotion/drake#23161), so without this every station built stays in the
        process. The station still steps; reading its camera raises StationClosedError."""
        for system in self.camera_systems:
            system.release()

    def port(self, name: str):
        """An exported port of the station by its name (see robot_io.sim.ports)."""
        for get, n in (
            (self.diagram.get_input_port, self.diagram.num_input_ports()),
            (self.diagram.get_output_port, self.diagram.num_output_ports()),
        ):
            for i in range(n):
                if get(i).get_name() == name:
                    return get(i)
        raise KeyError(name)

    def true_arm_q(self, context) -> np.ndarray:
        """The simulated arm's joint angles (rad), calibration error included."""
        q = self.plant.GetPositions(self.plant.GetMyContextFromRoot(context))
        return q[self.arm_q_indices]

    def true_car_x(self, context) -> float:
        """The car's position along its path (m, W frame)."""
        return float(self.plant.GetPositions(self.plant.GetMyContextFromRoot(context))[self.car_q_index])

    def X_WE_true(self, context) -> np.ndarray:
        pc = self.plant.GetMyContextFromRoot(context)
        return self.plant.GetFrameByName(self.params.tool_frame).CalcPoseInWorld(pc).GetAsMatrix4()

    def X_WC_true(self, context) -> np.ndarray:
        return self.X_WE_true(context) @ self.X_EC_true.GetAsMatrix4()

    def X_WB(self, context) -> np.ndarray:
        pc = self.plant.GetMyContextFromRoot(context)
        return self.plant.GetFrameByName(self.params.base_frame).CalcPoseInWorld(pc).GetAsMatrix4()


CAR_JOINTS = ("car_x", "car_y", "car_heading")


def _add_world(
    builder, params: RobotParams, scenario: Scenario, board: BoardSpec, time_step: float, charuco=None
):
    """The car on its planar joints (x, y along W, then its heading about z), the arm on
    the car, the floor and the board (the ChArUco board `charuco` in its place, if given)."""
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    arm, car, _ = add_arm(plant, params, with_car=True, weld_car=False)
    car_frame = plant.GetBodyByName("car", car).body_frame()
    sliders = [
        plant.AddRigidBody(name, car, SpatialInertia.SolidSphereWithMass(0.01, 0.01))
        for name in ("car_slider_x", "car_slider_y")
    ]
    parent = plant.world_frame()
    joints = []
    for name, child, axis in zip(
        CAR_JOINTS,
        [sliders[0].body_frame(), sliders[1].body_frame(), car_frame],
        ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]),
        strict=True,
    ):
        kind = RevoluteJoint if name == "car_heading" else PrismaticJoint
        joints.append(plant.AddJoint(kind(name, parent, child, axis)))
        parent = child
    clutter = scenario.clutter
    if scenario.target.present and charuco is not None:
        printed = charuco.printed_at(scenario.printed.charuco_scale)  # as the printer put it on paper
        add_charuco(plant, printed, X_from_matrix(scenario.X_WH() @ X_HK(printed)))
    elif scenario.target.present:
        add_board(plant, board, X_from_matrix(scenario.X_WH()), printed=scenario.printed)
    if not scenario.target.present or charuco is not None:  # no ring board to hold the board's clutter
        clutter = replace(clutter, items=tuple(i for i in clutter.items if i.surface != "board"))
    add_clutter(plant, clutter, scenario.X_WH(), BOARD_RGBA, FLOOR_TOP_M)
    X_floor = RigidTransform([0, 0, FLOOR_TOP_M - 0.005])
    floor = Box(6.0, 3.0, 0.01)
    plant.RegisterCollisionGeometry(plant.world_body(), X_floor, floor, "floor", CoulombFriction(0.8, 0.6))
    plant.RegisterVisualGeometry(
        plant.world_body(), X_floor, floor, "floor_visual", np.array([0.55, 0.5, 0.45, 1.0])
    )
    return plant, scene_graph, arm, car, joints


def camera_info(intr, scale: int = 1) -> CameraInfo:
    """Drake's camera for the intrinsics `intr` (OpenCV's: pixel centres at i; Drake puts
    them at i + 0.5), with `scale` times as many pixels along each side: each block of
    scale x scale of them covers one of `intr`'s pixels."""
    s = scale
    return CameraInfo(
        s * intr.width, s * intr.height, s * intr.fx, s * intr.fy, s * (intr.cx + 0.5), s * (intr.cy + 0.5)
    )


def room_lights(room: Room, brightness: float = 1.0) -> list[LightParameter]:
    """The room's lights and its fill (pegbot.models.room) as Drake's, at `brightness`
    (1 = nominal) times their intensities: a ceiling lamp a spot light pointing down, a
    window a directional light; each coloured as a black body at its temperature."""
    out = []
    for light in (*room.lights, *room.fill_lights()):
        color = Rgba(*light.rgb(), 1.0)
        intensity = light.intensity * brightness
        if light.kind == "ceiling":
            out.append(
                LightParameter(
                    type="spot",
                    frame="world",
                    position=list(light.position_m),
                    direction=[0.0, 0.0, -1.0],
                    cone_angle=light.cone_deg,
                    intensity=intensity,
                    color=color,
                )
            )
        else:
            d = np.asarray(light.direction, float)
            out.append(
                LightParameter(
                    type="directional",
                    frame="camera" if light.kind == "camera" else "world",
                    direction=list(d / np.linalg.norm(d)),
                    intensity=intensity,
                    color=color,
                )
            )
    return out


def camera_lights(brightness: float = 1.0) -> list[LightParameter]:
    """Two directional lights, one along the camera's view and one from above, at
    `brightness` times their intensities: the benchmarks' reference views."""
    return [
        LightParameter(
            type="directional", frame="camera", direction=[0.0, 0.0, 1.0], intensity=0.6 * brightness
        ),
        LightParameter(
            type="directional", frame="world", direction=[0.3, -0.2, -1.0], intensity=0.5 * brightness
        ),
    ]


# colour pixels rendered per image pixel along each side when the ChArUco board is in the
# world: a sensor pixel integrates the light over its area, so an edge across it comes out
# grey; the renderers draw no anti-aliasing, and the print's stair-stepped edges cost its
# corners ~0.1 px. The ring board's circles are measured by fits over hundreds of edge
# pixels and are rendered at the image's own size (a supersampled frame costs 2.7 times one).
CHARUCO_SUPERSAMPLING = 2


COLOR_ONLY_FAR_M = 10.0  # a colour-only camera's far clipping plane (m): past the room's walls


class RenderedCamera(LeafSystem):
    """The RGB-D camera, rendered (GL or VTK: `render.renderer()`) in a private copy of the
    world whose poses are set from the simulated plant's state only when a frame is read:
    the render engine then costs nothing while the simulation steps. Input: the plant's
    state. Outputs: the colour image at C, the true ranges (m) as the depth origin D sees
    them (in the depth stream's own profile; with `ideal_depth`, from C at the colour
    image's size), and the camera's velocity [w_C, v_C] (rad/s, m/s, in C)."""

    def __init__(
        self,
        params: RobotParams,
        scenario: Scenario,
        board: BoardSpec,
        X_EC_true: RigidTransform,
        ideal_depth: bool,
        charuco: CharucoSpec | None = None,
    ):
        super().__init__()
        builder = DiagramBuilder()
        plant, scene_graph, arm, _, _ = _add_world(builder, params, scenario, board, 0.0, charuco)
        plant.Finalize()
        engine = renderer()
        lights = room_lights(scenario.room, scenario.light_intensity)
        scene_graph.AddRenderer(engine, make_render_engine(engine, lights, scenario.room.shadows))
        cam = params.camera
        depth_intr = cam.intrinsics if ideal_depth else cam.depth.intrinsics
        X_CD = RigidTransform() if ideal_depth else RigidTransform(np.asarray(cam.depth.p_CD))
        far = 2 * cam.depth_max_m if cam.depth is not None else COLOR_ONLY_FAR_M
        color_core = RenderCameraCore(
            engine,
            camera_info(cam.intrinsics, 1 if charuco is None else CHARUCO_SUPERSAMPLING),
            ClippingRange(0.01, far),
            RigidTransform(),
        )
        depth_core = RenderCameraCore(engine, camera_info(depth_intr), ClippingRange(0.01, far), X_CD)
        tool_body = plant.GetFrameByName(params.tool_frame, arm).body()
        sensor = builder.AddSystem(
            RgbdSensor(
                plant.GetBodyFrameIdOrThrow(tool_body.index()),
                X_EC_true,
                ColorRenderCamera(color_core, False),
                DepthRenderCamera(depth_core, DepthRange(0.011, 0.99 * far)),
            )
        )
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
        self._diagram = builder.Build()
        self._context = self._diagram.CreateDefaultContext()
        self._plant, self._sensor = plant, sensor
        self._plant_context = plant.GetMyMutableContextFromRoot(self._context)
        self._sensor_context = sensor.GetMyContextFromRoot(self._context)
        self._tool_frame = tool_body.body_frame()
        self._X_EC = X_EC_true
        self._glare = None  # the print's highlight: (K, X_WH, the face's half-size, room, brightness)
        if scenario.target.present and charuco is None and scenario.room.gloss > 0:
            i = cam.intrinsics
            K = np.array([[i.fx, 0, i.cx], [0, i.fy, i.cy], [0, 0, 1.0]])
            half = (board.width_m / 2, board.height_m / 2)
            self._glare = (K, scenario.X_WH(), half, scenario.room, scenario.light_intensity)
        self._nq = plant.num_positions()
        self._state = self.DeclareVectorInputPort("plant_state", plant.num_multibody_states())
        w, h = cam.intrinsics.width, cam.intrinsics.height
        dw, dh = depth_intr.width, depth_intr.height
        self.DeclareAbstractOutputPort("color", lambda: Value(ImageRgba8U(w, h)), weak_calc(self._color))
        self.DeclareAbstractOutputPort("depth", lambda: Value(ImageDepth32F(dw, dh)), weak_calc(self._depth))
        self.DeclareVectorOutputPort("velocity", 6, self._velocity)

    def release(self) -> None:
        """Free the private world and its render engine (see SimDiagram.release)."""
        self._diagram = self._context = self._plant = self._sensor = None
        self._plant_context = self._sensor_context = self._tool_frame = None

    def _pose(self, context) -> None:
        if self._plant is None:
            raise StationClosedError("render a camera frame")
        self._plant.SetPositions(self._plant_context, self._state.Eval(context)[: self._nq])

    def _color(self, context, output):
        self._pose(context)
        fine = self._sensor.color_image_output_port().Eval(self._sensor_context).data
        out = output.get_mutable_value().mutable_data
        if fine.shape == out.shape:
            out[...] = fine
        else:  # each block of supersampled pixels averaged into one
            out[...] = cv2.resize(fine, (out.shape[1], out.shape[0]), interpolation=cv2.INTER_AREA)
        if self._glare is not None:
            X_WC = self._tool_frame.CalcPoseInWorld(self._plant_context) @ self._X_EC
            add_highlights(out[..., :3], X_WC.GetAsMatrix4(), *self._glare)

    def _depth(self, context, output):
        self._pose(context)
        output.set_value(self._sensor.depth_image_32F_output_port().Eval(self._sensor_context))

    def _velocity(self, context, output):
        if self._plant is None:
            raise StationClosedError("compute the camera's velocity")
        self._plant.SetPositionsAndVelocities(self._plant_context, self._state.Eval(context))
        X_WE = self._tool_frame.CalcPoseInWorld(self._plant_context)
        V_WE = self._tool_frame.CalcSpatialVelocityInWorld(self._plant_context)
        R_WC = X_WE.rotation() @ self._X_EC.rotation()
        p_EC_W = X_WE.rotation() @ self._X_EC.translation()
        v_W = V_WE.translational() + np.cross(V_WE.rotational(), p_EC_W)
        R_CW = R_WC.inverse()
        output.SetFromVector(np.concatenate([R_CW @ V_WE.rotational(), R_CW @ v_W]))


class D435iEffects(LeafSystem):
    """What the real D435i makes of the rendered images (pegbot.robot_io.sim.d435):
    the depth stream measured by the stereo pair and aligned to colour; the colour image
    through its sensor (`ColorSensor`: auto-exposure, with `white_balance` auto white
    balance, motion blur, the rolling shutter, noise growing with the gain). Noise comes
    from banks of seeded frames picked by the frame's time: deterministic and cheap."""

    def __init__(self, params: RobotParams, pixel_noise: float, seed: int, white_balance: bool = False):
        super().__init__()
        cam = params.camera
        self.cam = cam
        intr, dintr = cam.intrinsics, cam.depth.intrinsics
        rng = np.random.default_rng(seed)
        self.sensor = ColorSensor(cam, pixel_noise, rng, white_balance)  # its noise drawn first
        self._dep = rng.standard_normal((ColorSensor.BANK, dintr.height, dintr.width), dtype=np.float32)
        self.depth_stream = DepthStream(cam.depth, intr, cam.depth_max_m)
        self._color = self.DeclareAbstractInputPort("color_in", Value(ImageRgba8U(intr.width, intr.height)))
        self._depth = self.DeclareAbstractInputPort(
            "depth_in", Value(ImageDepth32F(dintr.width, dintr.height))
        )
        self._vel = self.DeclareVectorInputPort("velocity", 6)
        w, h = intr.width, intr.height
        self._rgb = np.empty((h, w, 3), np.uint8)  # the rendered image in 8-bit RGB, reused
        self.DeclareAbstractOutputPort(
            ports.COLOR_IMAGE, lambda: Value(ImageRgba8U(w, h)), weak_calc(self._out_color)
        )
        self.DeclareAbstractOutputPort(
            ports.DEPTH_IMAGE, lambda: Value(ImageDepth32F(w, h)), weak_calc(self._out_depth)
        )

    def release(self) -> None:
        """Free the noise banks, the work images and the depth stream's tables (see SimDiagram.release)."""
        self.sensor.release()
        self._dep = self.depth_stream = self._rgb = None

    def _out_color(self, context, output):
        rgb = cv2.cvtColor(self._color.Eval(context).data, cv2.COLOR_RGBA2RGB, dst=self._rgb)
        noisy = self.sensor(rgb, context.get_time(), self._vel.Eval(context))
        cv2.cvtColor(noisy, cv2.COLOR_RGB2RGBA, dst=output.get_mutable_value().mutable_data)

    def _out_depth(self, context, output):
        z = self._depth.Eval(context).data[..., 0]
        k = self.sensor.frame_index(context.get_time())
        self.depth_stream(z, self._dep[k], output.get_mutable_value().mutable_data[..., 0])


def build_sim_diagram(
    params: RobotParams,
    scenario: Scenario,
    *,
    camera: bool = True,
    meshcat: Meshcat | None = None,
    q0: np.ndarray | None = None,
    board: BoardSpec | None = None,
    charuco: CharucoSpec | None = None,
) -> SimDiagram:
    """Build the simulated station for `scenario`; the arm starts at `q0` (default: home).
    With `charuco`, that calibration board stands where the scenario's target board would."""
    board = board or load_board()
    q0 = params.home_q if q0 is None else np.asarray(q0, dtype=float)
    builder = DiagramBuilder()
    plant, scene_graph, arm, car, car_joints = _add_world(
        builder, params, scenario, board, TIME_STEP_S, charuco
    )
    _add_plant_actuators(plant, scene_graph, params, arm, car_joints)
    kinds = robot_parts(params)
    # the camera rides on the tool frame E (a body welded to link 4), with the mount error;
    # the world, the camera included, is the robot as built
    X_EC_true = X_from_matrix(params.as_built.camera.X_EC @ scenario.X_CC_error())
    world = SimBuild(builder, plant, scene_graph, arm, car, params, scenario, board, q0, charuco, X_EC_true)
    servos = resolve(kinds["actuators"].simulated)(world)
    motors = resolve(kinds["base"].simulated)(world)
    builder.ExportOutput(plant.get_state_output_port(), ports.TRUE_STATE)
    sim_camera = resolve(kinds["camera"].simulated)(world) if camera else None
    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder,
            scene_graph,
            meshcat,
            MeshcatVisualizerParams(role=Role.kIllustration, publish_period=1 / params.camera.frame_rate_hz),
        )
    diagram = builder.Build()
    arm_idx = np.array([plant.GetJointByName(n, arm).position_start() for n in params.joint_names])
    return SimDiagram(
        diagram,
        plant,
        scene_graph,
        servos,
        motors,
        params,
        scenario,
        board,
        meshcat,
        visualizer,
        arm_idx,
        car_joints[0].position_start(),
        X_EC_true,
        () if sim_camera is None else tuple(sim_camera.systems),
        sim_camera,
    )


def _add_plant_actuators(plant, scene_graph, params: RobotParams, arm, car_joints) -> None:
    """The car's joints driven by stiff PD motors, the arm's by PD servos saturated at the
    stall torque (N m); then the plant finalized, the arm's links not checked against
    each other."""
    plant.set_discrete_contact_approximation(DiscreteContactApproximation.kLagged)
    car_acts = [plant.AddJointActuator(f"{j.name()}_motor", j, 1e4) for j in car_joints]
    stall = params.servo.stall_torque()
    for name in params.joint_names:
        plant.AddJointActuator(f"{name}_servo", plant.GetJointByName(name, arm), stall)
    plant.Finalize()
    exclude_arm_self_collisions(plant, scene_graph, arm)
    for name in params.joint_names:
        plant.GetJointActuatorByName(f"{name}_servo").set_controller_gains(
            PdControllerGains(p=params.servo.stiffness_nm_per_rad, d=params.servo.damping_nms_per_rad)
        )
    for act in car_acts:
        plant.get_joint_actuator(act.index()).set_controller_gains(
            PdControllerGains(p=CAR_GAINS[0], d=CAR_GAINS[1])
        )


def add_rgbd_camera(
    builder, plant, built: RobotParams, scenario: Scenario, board, X_EC_true, charuco
) -> tuple:
    """The rendered RGB-D camera at `X_EC_true` on the tool and its D435i effects (or, with
    an ideal camera, plain noise), exported as the colour and depth ports. Returns the
    camera's systems (released by `SimDiagram.release`)."""
    intr = built.camera.intrinsics
    ideal = scenario.flaws.camera_ideal
    rgbd = builder.AddSystem(
        RenderedCamera(built, scenario, board, X_EC_true, ideal_depth=ideal, charuco=charuco)
    )
    rgbd.set_name("camera")
    builder.Connect(plant.get_state_output_port(), rgbd.GetInputPort("plant_state"))
    if ideal:
        depth_range = (built.camera.depth_min_m, built.camera.depth_max_m)
        noise = builder.AddSystem(
            CameraNoise(
                intr.width,
                intr.height,
                scenario.pixel_noise,
                scenario.depth_noise_m,
                depth_range,
                scenario.seed,
                built.camera.frame_rate_hz,
            )
        )
    else:
        noise = builder.AddSystem(
            D435iEffects(built, scenario.pixel_noise, scenario.seed, white_balance=scenario.white_balance)
        )
        builder.Connect(rgbd.GetOutputPort("velocity"), noise.GetInputPort("velocity"))
    builder.Connect(rgbd.GetOutputPort("color"), noise.GetInputPort("color_in"))
    builder.Connect(rgbd.GetOutputPort("depth"), noise.GetInputPort("depth_in"))
    builder.ExportOutput(noise.GetOutputPort(ports.COLOR_IMAGE), ports.COLOR_IMAGE)
    builder.ExportOutput(noise.GetOutputPort(ports.DEPTH_IMAGE), ports.DEPTH_IMAGE)
    return (rgbd, noise)


def make_simulator(station: SimDiagram, q0: np.ndarray | None = None) -> tuple[Simulator, object]:
    """A simulator with the arm at `q0` (+ the scenario's joint offsets), at rest, the car at its start."""
    params, scenario = station.params, station.scenario
    q0 = params.home_q if q0 is None else np.asarray(q0, dtype=float)
    sim = Simulator(station.diagram)
    context = sim.get_mutable_context()
    pc = station.plant.GetMyMutableContextFromRoot(context)
    q = station.plant.GetPositions(pc)
    q[station.arm_q_indices] = station.servos.true_angles(q0) + np.asarray(scenario.joint_offsets)
    q[station.car_q_index] = scenario.car_start_x
    station.plant.SetPositions(pc, q)
    station.port(ports.SERVO_COUNTS).FixValue(context, station.servos.codec.encode(q0))
    base = station.port(ports.BASE_VELOCITY)
    base.FixValue(context, np.zeros(base.size()))
    sim.Initialize()
    return sim, context


def images_to_numpy(
    color: ImageRgba8U, depth: ImageDepth32F, unit_m: float | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Drake images -> (BGR uint8 (H, W, 3), depth m (H, W), 0 = no return); with `unit_m`
    the depth in whole units of it, as the D435i's Z16 stream gives it (`z16_depth_m`)."""
    return _bgr(color), _depth_m(depth, unit_m)


def _bgr(color: ImageRgba8U) -> np.ndarray:
    return cv2.cvtColor(color.data, cv2.COLOR_RGBA2BGR)  # numpy's strided copy takes 30 times as long


def _depth_m(depth: ImageDepth32F, unit_m: float | None = None) -> np.ndarray:
    z = depth.data[..., 0]
    return z.astype(np.float64) if unit_m is None else z16_depth_m(z16_counts(z, unit_m), unit_m)


class SimCameraSource:
    """The simulated station's camera as a frame source: each read advances the simulator
    to the next camera frame and returns what the camera saw."""

    def __init__(self, station: SimDiagram, simulator: Simulator, context):
        self.station, self.simulator, self.context = station, simulator, context
        # the real camera's depth comes in whole millimetres (Z16); the ideal one's as rendered
        ideal = station.scenario.flaws.camera_ideal
        self.depth_unit_m = None if ideal else station.params.camera.depth_unit_m

    def read(self, timeout_s: float = 1.0) -> Frame:
        t = self.context.get_time() + 1.0 / self.station.params.camera.frame_rate_hz
        self.simulator.AdvanceTo(t)
        return self.frame()

    def frame(self) -> Frame:
        """The latest frame, without advancing time."""
        color, depth = images_to_numpy(
            self.station.port(ports.COLOR_IMAGE).Eval(self.context),
            self.station.port(ports.DEPTH_IMAGE).Eval(self.context),
            self.depth_unit_m,
        )
        return Frame(color, self.context.get_time(), depth, name="sim")

    def lazy_frame(self) -> Frame:
        """The latest frame, its depth rendered on first use (same instant only)."""
        ctx = self.context
        return Frame(
            _bgr(self.station.port(ports.COLOR_IMAGE).Eval(ctx)),
            ctx.get_time(),
            name="sim",
            render_depth=lambda: _depth_m(self.station.port(ports.DEPTH_IMAGE).Eval(ctx), self.depth_unit_m),
            clock=ctx.get_time,
        )

    def close(self) -> None:
        pass


class ColorOnlySource(SimCameraSource):
    """A colour-only simulated camera (a UVC camera) as a frame source: frames without depth,
    rectified with the robot's lens coefficients (`Rectifier`: robot.toml's `[camera]
    distortion`, what a calibration found; the lens the frames were bent by is the
    scenario's)."""

    def __init__(self, station: SimDiagram, simulator: Simulator, context):
        from pegbot.robot_io.rectify import Rectifier

        super().__init__(station, simulator, context)
        cam = station.params.camera
        self.rectify = Rectifier(cam.intrinsics, cam.distortion)

    def frame(self) -> Frame:
        color = self.rectify(_bgr(self.station.port(ports.COLOR_IMAGE).Eval(self.context)))
        return Frame(color, self.context.get_time(), name="sim")

    def lazy_frame(self) -> Frame:
        return self.frame()


class SimulatedStation:
    """The simulated robot behind the station interface, stepped by the mission's waits.
    The simulator's truth stays out of the interface: `world`, `simulator` and
    `context` are there for a judge beside it, which may watch every wait through
    `listeners` (callables run after each advance). The arm starts at rest at `q0` (rad,
    default home)."""

    def __init__(
        self,
        params: RobotParams,
        scenario: Scenario,
        meshcat: Meshcat | None = None,
        charuco: CharucoSpec | None = None,
        q0: np.ndarray | None = None,
    ):
        self.params, self.scenario = params, scenario
        self.world = build_sim_diagram(params, scenario, meshcat=meshcat, charuco=charuco, q0=q0)
        self.simulator, self.context = make_simulator(self.world, q0)
        self.camera = self.world.camera.source(self.world, self.simulator, self.context)
        self._servo = self.world.port(ports.SERVO_COUNTS)
        self._codec = self.world.servos.codec
        self._counts = self._codec.encode(self.params.home_q if q0 is None else np.asarray(q0, dtype=float))
        self._base = self.world.port(ports.BASE_VELOCITY)
        self._echo = self.world.port(ports.SERVO_COMMAND_ECHO)
        self.units = robot_parts(params)["actuators"].units
        self.listeners: list = []

    def time(self) -> float:
        return self.context.get_time()

    def wait(self, dt: float) -> None:
        self.simulator.AdvanceTo(self.context.get_time() + max(0.0, dt))
        for listener in self.listeners:
            listener()

    def read_frame(self) -> Frame:
        return self.camera.lazy_frame()

    def command_servos(self, q) -> None:
        q = np.asarray(q, dtype=float)
        if np.all(np.isfinite(q)):
            self.command_counts(self._codec.encode(q))
        else:  # the servos ignore a garbled command and hold
            self._servo.FixValue(self.context, np.full(4, np.nan))

    def command_counts(self, counts) -> None:
        self._counts = self._codec.clip_counts(np.asarray(counts, dtype=float))
        self._servo.FixValue(self.context, self._counts)

    def command_base(self, v) -> None:
        """The base's speed along its x (m/s), or a holonomic base's twist (vx, vy m/s, wz
        rad/s); what the base cannot take is left out (a track's sideways speed)."""
        v = np.atleast_1d(np.asarray(v, dtype=float))
        cmd = np.zeros(self._base.size())
        cmd[: min(cmd.size, v.size)] = v[: cmd.size]
        self._base.FixValue(self.context, cmd)

    def servo_echo(self) -> np.ndarray:
        return self._echo.Eval(self.context).copy()

    def joint_positions(self) -> np.ndarray | None:
        """Bus servos: each encoder's whole step at the joint's true angle now (its horn,
        the calibration error taken off: the servo reads its own shaft), as the host's
        calibration decodes it (rad); None for hobby servos, which report nothing."""
        from pegbot.models.servo_codec import BusServoCodec

        servos = self.world.servos
        if not isinstance(self._codec, BusServoCodec):
            return None
        plant = self.world.plant
        q = plant.GetPositions(plant.GetMyContextFromRoot(self.context))[self.world.arm_q_indices]
        steps = np.rint(servos.built_codec.exact_counts(q - servos.offsets, clip_pulse=False))
        return self._codec.decode(steps)

    def command_echo(self) -> CommandEcho:
        return CommandEcho(self.servo_echo(), self._counts.copy(), self.units)

    def halt(self) -> None:
        self.command_base(0.0)
        self.command_counts(self._counts)  # the servos hold the counts they have

    def close(self) -> None:
        """Free the camera's world and noise (SimDiagram.release): call when done with the
        station; its simulator still steps, its camera no longer reads."""
        self.world.release()
