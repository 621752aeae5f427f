"""Build a Drake MultibodyPlant + SceneGraph of the arm (and optionally the car)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.parsing import Parser
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.multibody.tree import FixedOffsetFrame, Frame, ModelInstanceIndex
from pydrake.systems.framework import DiagramBuilder

from pegbot.models.params import RobotParams


@dataclass
class ArmPlant:
    """A plant holding the arm, with handles to the frames that matter."""

    plant: MultibodyPlant
    scene_graph: object
    arm: ModelInstanceIndex
    car: ModelInstanceIndex | None
    frame_B: Frame
    frame_E: Frame
    frame_C: Frame
    joint_names: tuple[str, ...]

    def joint_position_indices(self) -> np.ndarray:
        """Indices in the plant's q of the four arm joints, in DH order."""
        return np.array([self.plant.GetJointByName(n, self.arm).position_start() for n in self.joint_names])


def X_from_matrix(X: np.ndarray) -> RigidTransform:
    """A 4x4 homogeneous matrix as a Drake RigidTransform."""
    return RigidTransform(RotationMatrix(np.asarray(X)[:3, :3]), np.asarray(X)[:3, 3])


def add_arm(
    plant: MultibodyPlant,
    params: RobotParams,
    *,
    with_car: bool = False,
    weld_car: bool = True,
    urdf: str | None = None,
) -> tuple[ModelInstanceIndex, ModelInstanceIndex | None, Frame]:
    """Add the arm (and the car) to `plant`; returns (arm, car, camera frame).

    Without the car, the arm's base frame B is welded to the world. With it, the car's
    frame is welded to the world when `weld_car`, else left free for the caller to joint.
    """
    parser = Parser(plant)
    if params.held_joints and urdf is None:  # the held joints fixed at their angles
        from pegbot.models.urdf_arm import held_urdf

        arm = parser.AddModelsFromString(held_urdf(params.arm_urdf, params.held_joints), "urdf")[0]
    else:
        arm = parser.AddModels(str(urdf or params.arm_urdf))[0]
    frame_B = plant.GetFrameByName(params.base_frame, arm)
    car = None
    if with_car:
        car = parser.AddModels(str(params.car_urdf))[0]
        frame_car = plant.GetBodyByName("car", car).body_frame()
        plant.WeldFrames(frame_car, frame_B, RigidTransform(params.p_CarB))
        if weld_car:
            plant.WeldFrames(plant.world_frame(), frame_car)
    else:
        plant.WeldFrames(plant.world_frame(), frame_B)
    frame_E = plant.GetFrameByName(params.tool_frame, arm)
    frame_C = plant.AddFrame(FixedOffsetFrame("camera", frame_E, X_from_matrix(params.camera.X_EC)))
    return arm, car, frame_C


def exclude_arm_self_collisions(
    plant: MultibodyPlant, scene_graph, arm: ModelInstanceIndex, context=None
) -> None:
    """Drop collision checks between the arm's own links: the real links sit side by side
    along the joint axes, while the model draws them in one plane, so folded poses would
    report contacts that do not happen. Applies to the model (or to `context` when given)."""
    from pydrake.geometry import CollisionFilterDeclaration, GeometrySet

    ids = []
    for i in plant.GetBodyIndices(arm):
        ids += plant.GetCollisionGeometriesForBody(plant.get_body(i))
    manager = (
        scene_graph.collision_filter_manager(context)
        if context is not None
        else scene_graph.collision_filter_manager()
    )
    manager.Apply(CollisionFilterDeclaration().ExcludeWithin(GeometrySet(ids)))


def build_arm_plant(
    params: RobotParams,
    *,
    with_car: bool = False,
    time_step: float = 0.0,
    builder: DiagramBuilder | None = None,
    urdf: str | None = None,
) -> ArmPlant:
    """Build and finalize a plant + scene graph with the arm (and the car, welded)."""
    builder = builder or DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step)
    arm, car, frame_C = add_arm(plant, params, with_car=with_car, urdf=urdf)
    plant.Finalize()
    return ArmPlant(
        plant=plant,
        scene_graph=scene_graph,
        arm=arm,
        car=car,
        frame_B=plant.GetFrameByName(params.base_frame, arm),
        frame_E=plant.GetFrameByName(params.tool_frame, arm),
        frame_C=frame_C,
        joint_names=params.joint_names,
    )
