"""The target board's hole is round for collision as for the judge: a peg touches its wall
once its axis strays the clearance from the hole's, in every direction, to within the
polygon's excess."""

import builtins

import numpy as np
import pytest
from pydrake.geometry import Cylinder
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from pegbot.models.board import HOLE_SIDES, add_board, load_board

PEG_RADIUS_M = 0.004
DISTANCE_TOL_M = 1e-7


@pytest.fixture(scope="module")
def probe():
    """A board at the world's origin (H = W) and a free peg-sized cylinder along z_H; a
    function of the peg's centre (m, in H) giving the smallest signed distance (m)."""
    board = load_board()
    builder = DiagramBuilder()
    plant, _ = AddMultibodyPlantSceneGraph(builder, 0.0)
    add_board(plant, board, RigidTransform())
    peg = plant.AddRigidBody(
        "peg",
        plant.AddModelInstance("peg"),
        SpatialInertia.SolidCylinderWithMass(0.01, 0.004, 0.02, [0, 0, 1]),
    )
    plant.RegisterCollisionGeometry(
        peg, RigidTransform(), Cylinder(PEG_RADIUS_M, 0.02), "peg", CoulombFriction(0.5, 0.5)
    )
    plant.Finalize()
    diagram = builder.Build()
    context = plant.GetMyMutableContextFromRoot(diagram.CreateDefaultContext())
    port = plant.get_geometry_query_input_port()

    def distance(p_H) -> float:
        plant.SetFreeBodyPose(context, peg, RigidTransform(np.asarray(p_H, float)))
        pairs = port.Eval(context).ComputeSignedDistancePairwiseClosestPoints(0.05)
        return builtins.min(p.distance for p in pairs)

    return board, distance


def test_a_peg_in_the_hole_touches_its_wall_at_the_clearance_in_every_direction(probe):
    board, distance = probe
    clearance = board.clearance_m(PEG_RADIUS_M)
    excess = board.hole_wall_excess_m(PEG_RADIUS_M)
    rng = np.random.default_rng(29)
    for angle in rng.uniform(0.0, 2.0 * np.pi, 40):
        u = np.array([np.cos(angle), np.sin(angle), 0.0])
        depth = np.array([0.0, 0.0, 0.015])  # the peg's centre 15 mm in, its ends inside the board
        assert distance(depth + 0.999 * clearance * u) > -DISTANCE_TOL_M
        assert distance(depth + (clearance + excess) * 1.001 * u) < 0.0
        # the wall, not a corner of the plate, is what it meets: at most the excess away
        assert distance(depth + clearance * u) == pytest.approx(0.0, abs=excess + DISTANCE_TOL_M)


def test_the_polygon_is_within_a_hundredth_of_a_millimetre_of_the_circle(probe):
    board, _ = probe
    assert HOLE_SIDES >= 32
    assert board.hole_wall_excess_m(PEG_RADIUS_M) < 1e-5


def test_a_peg_beside_the_hole_meets_the_face(probe):
    board, distance = probe
    # the peg's front end 1 mm in front of the face, 20 mm beside the hole: 1 mm away
    assert distance([0.02, 0.0, -0.011]) == pytest.approx(0.001, abs=DISTANCE_TOL_M)
    # pushed 2 mm into the face there: 2 mm deep
    assert distance([0.02, 0.0, -0.008]) == pytest.approx(-0.002, abs=DISTANCE_TOL_M)
