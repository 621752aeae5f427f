"""The separating-axis bounds never exceed SceneGraph's signed distance, and a sweep that asks
SceneGraph only where they do not settle it finds what asking at every sample finds."""

import numpy as np
import pytest
from pydrake.common.eigen_geometry import Quaternion
from pydrake.geometry import Box, Capsule, Cylinder, ProximityProperties, Sphere
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.framework import DiagramBuilder

from pegbot.planning.collisions import SWEEP_TOL_M, CollisionChecker, X_BH_of
from pegbot.planning.insertion import HoleTarget, InsertionRequest
from pegbot.planning.planner import VerifiedPlanner
from pegbot.planning.separation import SweepBounds
from pegbot.planning.verification import COLLISION_RATE_HZ, VERIFY_RATE_HZ

FCL_NOISE_M = 1e-9  # SceneGraph's own distances scatter by about this about the exact one
SHAPES = (
    lambda r: Box(*r.uniform(0.005, 0.08, 3)),
    lambda r: Cylinder(r.uniform(0.003, 0.04), r.uniform(0.005, 0.1)),
    lambda r: Sphere(r.uniform(0.003, 0.05)),
    lambda r: Capsule(r.uniform(0.003, 0.03), r.uniform(0.005, 0.08)),
)


def random_pose(rng, spread_m):
    q = rng.normal(size=4)
    return RigidTransform(
        RotationMatrix(Quaternion(q / np.linalg.norm(q))), rng.uniform(-spread_m, spread_m, 3)
    )


def pair_scene(shape_a, shape_b):
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    ids = []
    for name, shape in (("a", shape_a), ("b", shape_b)):
        body = plant.AddRigidBody(name, SpatialInertia.SolidSphereWithMass(0.1, 0.01))
        ids.append(
            plant.RegisterCollisionGeometry(body, RigidTransform(), shape, name, ProximityProperties())
        )
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return plant, scene_graph, plant.GetMyMutableContextFromRoot(context), ids


def test_a_gap_bound_never_exceeds_the_signed_distance():
    rng = np.random.default_rng(11)
    apart = overlapping = tight = 0
    for trial in range(400):
        shape_a, shape_b = SHAPES[trial % 4](rng), SHAPES[(trial // 4) % 4](rng)
        plant, scene_graph, ctx, (g_a, g_b) = pair_scene(shape_a, shape_b)
        X_WA, X_WB = random_pose(rng, 0.05), random_pose(rng, 0.05)
        plant.SetFreeBodyPose(ctx, plant.GetBodyByName("a"), X_WA)
        plant.SetFreeBodyPose(ctx, plant.GetBodyByName("b"), X_WB)
        query = plant.get_geometry_query_input_port().Eval(ctx)
        try:
            d = query.ComputeSignedDistancePairClosestPoints(g_a, g_b).distance
        except RuntimeError:  # a pair SceneGraph does not measure in penetration
            continue
        bounds = SweepBounds(scene_graph.model_inspector(), {g_a: 0}, [g_b], cap_m=np.inf)
        bounds.set_still_poses(query)
        low = bounds.lower_bounds(X_WA.GetAsMatrix4()[None, None])[0]
        assert low <= d + FCL_NOISE_M, (trial, type(shape_a).__name__, type(shape_b).__name__, low, d)
        apart += d > 0
        overlapping += d < 0
        tight += abs(low - d) < 1e-6
    assert apart > 100 and overlapping > 50  # both sides of contact were tried
    assert tight > 50  # and the bound is often the distance itself, not a trivial one


def test_two_boxes_face_to_face_are_bounded_by_their_distance():
    plant, scene_graph, ctx, (g_a, g_b) = pair_scene(Box(0.02, 0.02, 0.02), Box(0.04, 0.03, 0.01))
    X_WA = RigidTransform([0.0, 0.0, 0.0])
    plant.SetFreeBodyPose(ctx, plant.GetBodyByName("a"), X_WA)
    plant.SetFreeBodyPose(ctx, plant.GetBodyByName("b"), RigidTransform([0.037, 0.005, 0.0]))
    query = plant.get_geometry_query_input_port().Eval(ctx)
    bounds = SweepBounds(scene_graph.model_inspector(), {g_a: 0}, [g_b], cap_m=np.inf)
    bounds.set_still_poses(query)
    assert bounds.lower_bounds(X_WA.GetAsMatrix4()[None, None])[0] == pytest.approx(0.007, abs=1e-15)


@pytest.fixture(scope="module")
def planned(params):
    vp = VerifiedPlanner(params)
    rng = np.random.default_rng(3)
    plans = []
    for _ in range(3):
        yaw = rng.uniform(-2.0, -1.1)
        p = rng.uniform(0.22, 0.27) * np.array([np.cos(yaw), np.sin(yaw), 0.0]) + [
            0.0,
            0.0,
            rng.uniform(0.03, 0.11),
        ]
        plans.append(
            vp.planner.plan(
                InsertionRequest(HoleTarget.make(p, [np.cos(yaw), np.sin(yaw), 0.0]), params.home_q)
            )
        )
    return CollisionChecker(params, vp.verifier.board), plans


def every_sample(checker, qs):
    """The sweep asked at every row: the smallest distance, the contact pairs in the order
    met and the first row in contact."""
    found = [checker.min_distance(q) for q in qs]
    met = [i for i, (_, names) in enumerate(found) if names]
    pairs = list(dict.fromkeys(n for i in met for n in found[i][1]))
    return min(d for d, _ in found), pairs, (met[0] if met else None)


def samples(plan):
    _, q, _, _ = plan.sample(VERIFY_RATE_HZ)
    return q[:: int(round(VERIFY_RATE_HZ / COLLISION_RATE_HZ))]


def test_the_sweep_finds_what_every_sample_finds(planned):
    checker, plans = planned
    for plan in plans:
        checker.set_hole(plan.hole)
        qs = samples(plan)
        best, pairs, first = checker.sweep(qs)
        full_best, full_pairs, full_first = every_sample(checker, qs)
        assert full_best - FCL_NOISE_M <= best <= full_best + SWEEP_TOL_M + FCL_NOISE_M
        assert (pairs, first) == (full_pairs, full_first) == ([], None)


def test_the_sweep_finds_every_contact_a_misplaced_board_makes(planned):
    checker, plans = planned
    plan = plans[0]
    X = X_BH_of(plan.hole).GetAsMatrix4()
    X[:3, 3] += 0.004 * X[:3, 0]  # the hole 4 mm across its axis from where the plan puts it
    checker.set_pose_in_B(X)
    qs = samples(plan)
    best, pairs, first = checker.sweep(qs)
    full_best, full_pairs, full_first = every_sample(checker, qs)
    assert full_best < 0.0 and full_pairs
    assert best == pytest.approx(full_best, abs=FCL_NOISE_M)
    assert (pairs, first) == (full_pairs, full_first)


def test_the_board_clearance_is_the_nearest_of_every_sample(planned):
    checker, plans = planned
    for plan in plans:
        checker.set_hole(plan.hole)
        qs = samples(plan)
        best, row = checker.board_clearance(qs)
        every = checker.board_distances(qs)
        assert every.min() - FCL_NOISE_M <= best <= every.min() + SWEEP_TOL_M + FCL_NOISE_M
        assert row is not None and every[row] == pytest.approx(best, abs=1e-15)


def _inside_boxes(checker, q, points_B):
    """Each of the robot's own box geometries (body/name) holding one of `points_B` (m, in
    B) at q: their poses from the plant, the containment by hand (half-sizes)."""
    from pydrake.geometry import Box

    from pegbot.planning.collisions import BOARD_SCOPE

    checker._set_arm(q)
    query = checker._query_port.Eval(checker.plant_context)
    X_WB = checker._frame_B.CalcPoseInWorld(checker.plant_context).GetAsMatrix4()
    pts_W = points_B @ X_WB[:3, :3].T + X_WB[:3, 3]
    out = set()
    for g in checker._proximity:
        name = checker._inspector.GetName(g)
        shape = checker._inspector.GetShape(g)
        if name.startswith(BOARD_SCOPE) or name.endswith(("::peg", "::camera")):
            continue
        assert isinstance(shape, Box), name  # the packaged robot's own shapes are boxes
        X_GW = query.GetPoseInWorld(g).inverse().GetAsMatrix4()
        p_G = pts_W @ X_GW[:3, :3].T + X_GW[:3, 3]
        half = np.array([shape.width(), shape.depth(), shape.height()]) / 2
        if np.any(np.all(np.abs(p_G) <= half, axis=1)):
            body = checker.plant.GetBodyFromFrameId(checker._inspector.GetFrameId(g)).name()
            out.add(f"{body}/{name.split('::')[-1]}")
    return out


def test_the_view_is_blocked_by_exactly_the_bodies_its_rays_pass_through(params):
    """The wrist tilted up from the search pose brings the forearm into the camera's view
    of a disc ahead: `view_blockers` names the bodies that hold a point of its rays, as a
    containment test by hand finds them; at the search pose the view is clear."""
    from pegbot.planning.collisions import VIEW_RAY_CLEAR_M, VIEW_RAY_STEP_M, VIEW_RIM_RAYS
    from pegbot.planning.kinematics import ArmKinematics
    from pegbot.planning.search_pose import RING_RADIUS_M

    checker = CollisionChecker(params, VerifiedPlanner(params).verifier.board)
    kin, X_EC = ArmKinematics.from_params(params), params.camera.X_EC
    seen = {}
    for tilt in (-0.2, 0.0, 0.15, 0.3, 0.45):
        q = params.home_q + [0.0, 0.0, 0.0, tilt]
        X_BC = kin.fk(q) @ X_EC
        p_B = X_BC[:3, :3] @ [0.0, 0.0, 0.25] + X_BC[:3, 3]
        blockers = checker.view_blockers(q, X_EC, p_B, RING_RADIUS_M)
        # the rays by hand: the same disc, every sample along them
        axis = (p_B - X_BC[:3, 3]) / np.linalg.norm(p_B - X_BC[:3, 3])
        u = np.cross(axis, [0.0, 0.0, 1.0])
        u /= np.linalg.norm(u)
        v = np.cross(axis, u)
        a = np.linspace(0.0, 2 * np.pi, VIEW_RIM_RAYS, endpoint=False)
        ends = np.vstack([p_B, p_B + RING_RADIUS_M * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * v)])
        pts = []
        for end in ends:
            n = np.linalg.norm(end - X_BC[:3, 3])
            t = np.arange(VIEW_RAY_CLEAR_M, n - VIEW_RAY_CLEAR_M, VIEW_RAY_STEP_M) / n
            pts.append(X_BC[:3, 3] + t[:, None] * (end - X_BC[:3, 3]))
        assert set(blockers) == _inside_boxes(checker, q, np.vstack(pts)), tilt
        seen[tilt] = blockers
    assert seen[0.0] == [] and seen[-0.2] == []
    assert seen[0.45], "tilted up this far the forearm is in view"
