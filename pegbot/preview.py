"""Meshcat previews: a plan replayed on the arm, the car and the board, saved as one
self-contained HTML page (Drake's `Meshcat.StaticHtml()`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from pegbot.exceptions import UsageError
from pegbot.models import RobotParams
from pegbot.models.board import add_board, load_board
from pegbot.models.plant import add_arm
from pegbot.planning.collisions import X_BH_of
from pegbot.planning.insertion import Plan
from pegbot.robot_io.station import StationWrapper

PREVIEW_RATE_HZ = 30.0
CAMERA_IN_WORLD = np.array([0.55, 0.35, 0.45])  # m, behind-left of the car, looking at the arm
TARGET_IN_WORLD = np.array([0.0, -0.15, 0.12])
_meshcat: Meshcat | None = None


def shared_meshcat() -> Meshcat:
    """One Meshcat server per process (each one holds a port). Drake's line naming its URL
    is kept quiet: a command whose user may open it says so itself (`--live`), and the
    others' server is gone once they exit."""
    import logging

    global _meshcat
    if _meshcat is None:
        drake = logging.getLogger("drake")
        level = drake.level
        drake.setLevel(logging.WARNING)
        try:
            _meshcat = Meshcat()
        finally:
            drake.setLevel(level)
    return _meshcat


def write_plan_preview(
    params: RobotParams, plan: Plan, path: Path | str, rate_hz: float = PREVIEW_RATE_HZ
) -> Path:
    """Replay `plan` (times in s) in Meshcat and save the recording as a self-contained HTML file."""
    meshcat = shared_meshcat()
    meshcat.Delete()
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    arm, _, _ = add_arm(plant, params, with_car=True)
    frame_B = plant.GetFrameByName(params.base_frame, arm)
    add_board(plant, load_board(), X_BH_of(plan.hole), frame_B)
    plant.Finalize()
    vis = MeshcatVisualizer.AddToBuilder(
        builder,
        scene_graph,
        meshcat,
        MeshcatVisualizerParams(role=Role.kIllustration, publish_period=1.0 / rate_hz),
    )
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyMutableContextFromRoot(context)
    idx = np.array([plant.GetJointByName(n, arm).position_start() for n in params.joint_names])
    vis.StartRecording(set_transforms_while_recording=False)
    t_all = np.arange(0.0, plan.duration + 1e-9, 1.0 / rate_hz)
    q_all = plan.evaluate(t_all)
    for t, q in zip(t_all, q_all, strict=True):
        context.SetTime(float(t))
        qp = plant.GetPositions(plant_context)
        qp[idx] = q
        plant.SetPositions(plant_context, qp)
        diagram.ForcedPublish(context)
    vis.StopRecording()
    vis.PublishRecording()
    meshcat.SetProperty("/Background", "visible", False)
    meshcat.SetCameraPose(CAMERA_IN_WORLD, TARGET_IN_WORLD)
    path = Path(path)
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(meshcat.StaticHtml())
    except OSError as e:
        raise UsageError(f"cannot write {path}: {e.strerror or e}") from None
    return path


def look_at_run(meshcat: Meshcat, p_W_target: np.ndarray) -> None:
    """Point the saved page's camera at the end of a run: the car beside the target."""
    p = np.asarray(p_W_target, dtype=float)
    meshcat.SetProperty("/Background", "visible", False)
    meshcat.SetCameraPose(p + np.array([0.55, 0.6, 0.3]), p + np.array([0.0, 0.1, -0.05]))


LIVE_RATE_HZ = 30.0  # the live view's refresh (Hz of the station's clock)
COMMANDED_OPACITY = 0.35  # the commanded arm is drawn see-through over the echoed one


class LiveArmView:
    """The robot as its host knows it, live in Meshcat: the echoed arm (the angles the servos
    were last told, after clamping and quantisation; on the car) solid, and the commanded
    arm (what the mission asked) see-through over it. No camera and no truth: on the real
    robot nothing else is known (the car is drawn where the arm's base is, not where it
    has driven). `show(q_commanded, q_echo)` (rad) redraws both."""

    def __init__(self, params: RobotParams, meshcat: Meshcat):
        self.params, self.meshcat = params, meshcat
        self._views = []
        for prefix in ("echoed", "commanded"):
            builder = DiagramBuilder()
            plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
            arm, _, _ = add_arm(plant, params, with_car=True)
            plant.Finalize()
            MeshcatVisualizer.AddToBuilder(
                builder,
                scene_graph,
                meshcat,
                MeshcatVisualizerParams(
                    role=Role.kIllustration, prefix=prefix, delete_on_initialization_event=False
                ),
            )
            diagram = builder.Build()
            context = diagram.CreateDefaultContext()
            idx = np.array([plant.GetJointByName(n, arm).position_start() for n in params.joint_names])
            self._views.append((diagram, plant, context, plant.GetMyMutableContextFromRoot(context), idx))
        meshcat.SetProperty("commanded", "modulated_opacity", COMMANDED_OPACITY)
        self.shown: tuple[np.ndarray, np.ndarray] | None = None

    def show(self, q_commanded, q_echo, t: float = 0.0) -> None:
        for (diagram, plant, context, pc, idx), q in zip(self._views, (q_echo, q_commanded), strict=True):
            qp = plant.GetPositions(pc)
            qp[idx] = np.asarray(q, dtype=float)
            plant.SetPositions(pc, qp)
            context.SetTime(float(t))
            diagram.ForcedPublish(context)
        self.shown = (np.asarray(q_commanded, dtype=float).copy(), np.asarray(q_echo, dtype=float).copy())

    def positions(self, which: str) -> np.ndarray:
        """The joint angles (rad) drawn for "echoed" or "commanded"."""
        _, plant, _, pc, idx = self._views[0 if which == "echoed" else 1]
        return plant.GetPositions(pc)[idx]


class LiveStation(StationWrapper):
    """A station that draws itself in a LiveArmView as it runs (at most LIVE_RATE_HZ on its
    clock): every call passes through to `station` unchanged."""

    def __init__(self, station, view: LiveArmView):
        super().__init__(station)
        self.view = view
        self._q = np.asarray(station.servo_echo(), dtype=float)
        self._next = -np.inf

    def _draw(self, force: bool = False) -> None:
        t = self._station.time()
        if force or t >= self._next:
            self._next = t + 1.0 / LIVE_RATE_HZ
            self.view.show(self._q, self._station.servo_echo(), t)

    def command_servos(self, q) -> None:
        self._q = np.asarray(q, dtype=float)
        self._station.command_servos(q)
        self._draw()

    def command_counts(self, counts) -> None:
        self._station.command_counts(counts)
        self._q = np.asarray(self._station.servo_echo(), dtype=float)  # the angles they stand for
        self._draw()

    def wait(self, dt: float) -> None:
        self._station.wait(dt)
        self._draw()

    def halt(self) -> None:
        self._station.halt()
        self._draw(force=True)
