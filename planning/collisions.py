"""The arm, the car and a movable target board in one SceneGraph: signed distances at one
arm position, and the smallest along many, asked of SceneGraph only where a separating-axis
bound (`planning.separation`) does not settle it. Units: rad, m.
"""

from __future__ import annotations

from contextlib import contextmanager

import numpy as np
from pydrake.geometry import CollisionFilterDeclaration, GeometrySet
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
from pydrake.systems.framework import DiagramBuilder

from pegbot.models import RobotParams
from pegbot.models.board import BoardSpec, add_board
from pegbot.models.plant import X_from_matrix, add_arm, exclude_arm_self_collisions
from pegbot.models.scenario import hole_frame
from pegbot.planning.insertion import HoleTarget
from pegbot.planning.kinematics import ArmKinematics
from pegbot.planning.separation import SweepBounds

COLLISION_QUERY_M = 0.02  # distances beyond this are reported as this
# The camera's view of a disc is checked along rays from its origin to the disc's centre and
# VIEW_RIM_RAYS points of its rim, sampled every VIEW_RAY_STEP_M from VIEW_RAY_CLEAR_M out
# to VIEW_RAY_CLEAR_M short of the disc (m).
VIEW_RIM_RAYS = 16
VIEW_RAY_STEP_M = 0.004
VIEW_RAY_CLEAR_M = 0.005
SWEEP_TOL_M = 1e-9  # a sweep's smallest distance is within this of every sample's
BOARD_SCOPE, ARM_SCOPE = "board::", "pegbot_arm::"  # the collision geometries' model scopes


def X_BH_of(hole: HoleTarget) -> RigidTransform:
    """Pose of the hole frame H in B: z_H along the axis, x_H horizontal."""
    return X_from_matrix(hole_frame(hole.p_BH, hole.axis_B))


class CollisionChecker:
    """The arm, the car and a movable target board in one SceneGraph, for distance queries."""

    def __init__(self, params: RobotParams, board: BoardSpec):
        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        arm, car, _ = add_arm(plant, params, with_car=True)
        self.board_instance = add_board(plant, board, RigidTransform(), None, "board", weld=False)
        plant.Finalize()
        self.plant, self.scene_graph = plant, scene_graph
        self.diagram = builder.Build()
        self.context = self.diagram.CreateDefaultContext()
        self.plant_context = plant.GetMyMutableContextFromRoot(self.context)
        self.sg_context = scene_graph.GetMyMutableContextFromRoot(self.context)
        exclude_arm_self_collisions(plant, scene_graph, arm, self.sg_context)
        inspector = scene_graph.model_inspector()
        self._board_body = plant.GetBodyByName("board", self.board_instance)
        self._frame_B = plant.GetFrameByName(params.base_frame, arm)
        self._inspector = inspector
        self._query_port = plant.get_geometry_query_input_port()
        self._arm_idx = np.array([plant.GetJointByName(n, arm).position_start() for n in params.joint_names])
        # the arm's own positions, set alone, when they are exactly its joints in order
        own = plant.num_positions(arm) == len(self._arm_idx) and np.all(np.diff(self._arm_idx) == 1)
        self._arm = arm if own else None
        self._arm_bodies = [plant.get_body(i) for i in plant.GetBodyIndices(arm)]
        self._proximity = [g for g in inspector.GetAllGeometryIds() if inspector.GetProximityProperties(g)]
        body_row = {body.index(): k for k, body in enumerate(self._arm_bodies)}
        moving, still = {}, []
        for g in self._proximity:
            body = plant.GetBodyFromFrameId(inspector.GetFrameId(g))
            if body.model_instance() == arm:
                moving[g] = body_row[body.index()]
            else:
                still.append(g)
        self._moving = moving
        self._bounds = SweepBounds(inspector, moving, still, COLLISION_QUERY_M)
        self._board_bounds: dict[tuple[str, ...], SweepBounds] = {}
        self._kin = ArmKinematics.from_params(params)
        self._links = self._body_links()

    def _body_links(self) -> list[tuple[int, np.ndarray]] | None:
        """For each arm body, the kinematics' link frame it is fixed to (-1: the base
        frame B) and its pose in that frame, found at one configuration and checked at two
        more (1e-9 m); None when a body is fixed to none of them (poses then come from the
        plant at each sample)."""
        rng = np.random.default_rng(0)
        lo, hi = np.array(self._kin.limits.lower), np.array(self._kin.limits.upper)
        qs = lo + (hi - lo) * rng.uniform(0.1, 0.9, (3, len(lo)))
        X_B = self._X_B_bodies(qs)
        frames = np.concatenate(
            [np.broadcast_to(np.eye(4), (3, 1, 4, 4)), self._kin.link_transforms(qs)], axis=1
        )
        links = []
        for b in range(len(self._arm_bodies)):
            for j in range(frames.shape[1]):
                X_L_body = np.linalg.inv(frames[:, j]) @ X_B[:, b]
                if np.allclose(X_L_body, X_L_body[0], rtol=0.0, atol=1e-9):
                    links.append((j - 1, X_L_body[0]))
                    break
            else:
                return None
        return links

    def _X_B_bodies(self, qs: np.ndarray) -> np.ndarray:
        """The arm bodies' poses in B (N, bodies, 4, 4) at each row of qs, from the plant."""
        X = np.empty((len(qs), len(self._arm_bodies), 4, 4))
        for k, q in enumerate(qs):
            self._set_arm(q)
            X_BW = self._frame_B.CalcPoseInWorld(self.plant_context).inverse()
            for b, body in enumerate(self._arm_bodies):
                X[k, b] = (X_BW @ self.plant.EvalBodyPoseInWorld(self.plant_context, body)).GetAsMatrix4()
        return X

    def set_hole(self, hole: HoleTarget) -> None:
        """Place the board so that its hole frame is at the hole (given in B)."""
        X_WB = self._frame_B.CalcPoseInWorld(self.plant_context)
        X_WH = X_WB @ X_BH_of(hole)
        self.plant.SetFreeBodyPose(self.plant_context, self._board_body, X_WH)

    def set_pose_in_B(self, X_BH: np.ndarray) -> None:
        """Place the board so that its hole frame is at X_BH (4x4, m, in B)."""
        X_WB = self._frame_B.CalcPoseInWorld(self.plant_context)
        self.plant.SetFreeBodyPose(self.plant_context, self._board_body, X_WB @ X_from_matrix(X_BH))

    def _set_arm(self, q: np.ndarray) -> None:
        if self._arm is not None:
            self.plant.SetPositions(self.plant_context, self._arm, q)
        else:
            qp = self.plant.GetPositions(self.plant_context)
            qp[self._arm_idx] = q
            self.plant.SetPositions(self.plant_context, qp)

    def min_distance(self, q: np.ndarray) -> tuple[float, list[str]]:
        """Smallest signed distance (m) between the arm and anything else at q, and the
        names of the pairs in contact (distance < 0)."""
        self._set_arm(q)
        query = self._query_port.Eval(self.plant_context)
        pairs = query.ComputeSignedDistancePairwiseClosestPoints(COLLISION_QUERY_M)
        distances = [p.distance for p in pairs]
        best = min(distances, default=COLLISION_QUERY_M)
        if best >= 0.0:
            return min(best, COLLISION_QUERY_M), []
        name = self._inspector.GetName
        return best, [
            f"{name(p.id_A)} / {name(p.id_B)}" for p, d in zip(pairs, distances, strict=True) if d < 0.0
        ]

    def view_blockers(
        self, q: np.ndarray, X_EC: np.ndarray, p_B: np.ndarray, radius_m: float, skip=("peg", "camera")
    ) -> list[str]:
        """The robot's own collision geometries (the arm's and the car's, the board's never;
        those named in `skip` left out: the peg is meant to be in view) that stand between
        the camera (mounted at X_EC on the tool, 4x4 m) at arm angles q (rad) and a disc of
        `radius_m` (m) about p_B (m, in B) facing it: those any of the rays from the
        camera's origin to the disc's centre and rim (VIEW_RIM_RAYS) passes through, each as
        "body/geometry". Empty when the view is clear."""
        self._set_arm(np.asarray(q, dtype=float))
        X_BC = self._kin.fk(q) @ X_EC
        p_BC, p_B = X_BC[:3, 3], np.asarray(p_B, dtype=float)
        axis = p_B - p_BC
        length = float(np.linalg.norm(axis))
        if length <= 2 * VIEW_RAY_CLEAR_M:
            return []
        axis /= length
        u = np.cross(axis, [0.0, 0.0, 1.0])
        u = u / np.linalg.norm(u) if np.linalg.norm(u) > 1e-9 else np.array([1.0, 0.0, 0.0])
        v = np.cross(axis, u)
        a = np.linspace(0.0, 2 * np.pi, VIEW_RIM_RAYS, endpoint=False)
        ends = np.vstack([p_B, p_B + radius_m * (np.cos(a)[:, None] * u + np.sin(a)[:, None] * v)])
        X_WB = self._frame_B.CalcPoseInWorld(self.plant_context).GetAsMatrix4()
        query = self._query_port.Eval(self.plant_context)
        name = self._inspector.GetName
        skipped = {f"{ARM_SCOPE}{k}" for k in skip}
        found: dict[str, None] = {}
        for end in ends:
            ray = end - p_BC
            n = float(np.linalg.norm(ray))
            for t in np.arange(VIEW_RAY_CLEAR_M, n - VIEW_RAY_CLEAR_M, VIEW_RAY_STEP_M) / n:
                p_W = X_WB[:3, :3] @ (p_BC + t * ray) + X_WB[:3, 3]
                for d in query.ComputeSignedDistanceToPoint(p_W, 0.0):
                    g = name(d.id_G)
                    if d.distance <= 0.0 and not g.startswith(BOARD_SCOPE) and g not in skipped:
                        body = self.plant.GetBodyFromFrameId(self._inspector.GetFrameId(d.id_G)).name()
                        found[f"{body}/{g.split('::')[-1]}"] = None
        return list(found)

    def sweep(self, qs: np.ndarray) -> tuple[float, list[str], int | None]:
        """`min_distance` over the rows of qs (N, 4) rad: the smallest (m, at most
        COLLISION_QUERY_M, negative in contact), the pairs in contact in the order of the rows
        met, and the first row in contact (None without one); see `_nearest_rows`."""
        touching = {}

        def ask(i: int) -> float:
            d, touching[i] = self.min_distance(qs[i])
            return d

        qs = np.asarray(qs, dtype=float)
        best, _ = self._nearest_rows(qs, self._bounds, ask, contacts=True)
        met = sorted(i for i, names in touching.items() if names)
        pairs = list(dict.fromkeys(name for i in met for name in touching[i]))
        return best, pairs, (met[0] if met else None)

    def board_clearance(self, qs: np.ndarray, skip: tuple[str, ...] = ("peg",)) -> tuple[float, int | None]:
        """The smallest of `board_distances` over the rows of qs (N, 4) rad (m, at most
        COLLISION_QUERY_M) and its row (None when none is nearer); see `_nearest_rows`."""
        qs = np.asarray(qs, dtype=float)
        if skip not in self._board_bounds:
            board, arm = self._board_and_arm(skip)
            moving = {g: self._moving[g] for g in arm}
            self._board_bounds[skip] = SweepBounds(self._inspector, moving, board, COLLISION_QUERY_M)
        with self._board_only(skip) as ask:
            best, row = self._nearest_rows(qs, self._board_bounds[skip], lambda i: ask(qs[i]), contacts=False)
        return best, (row if best < COLLISION_QUERY_M else None)

    def _nearest_rows(self, qs, bounds: SweepBounds, ask, contacts: bool) -> tuple[float, int | None]:
        """Ask SceneGraph (`ask(row)`, a distance in m) at the rows of qs in the order of
        their separating-axis bounds (`SweepBounds`; a row the same as the one before is
        left out) until every bound left is at least the smallest distance found less
        SWEEP_TOL_M (with `contacts`, and not below zero, so that every row in contact is
        asked): the smallest (m, at most COLLISION_QUERY_M), within SWEEP_TOL_M of asking at
        every row, and the row it was found at."""
        held = np.zeros(len(qs), dtype=bool)
        held[1:] = np.all(qs[1:] == qs[:-1], axis=1)
        rows = np.flatnonzero(~held)
        low = self._bounds_at(qs[rows], bounds)
        best, at, asked = COLLISION_QUERY_M, None, False
        for k in np.argsort(low, kind="stable"):
            floor = max(best - SWEEP_TOL_M, 0.0) if contacts else best - SWEEP_TOL_M
            if asked and low[k] >= floor:
                break
            d, asked = ask(int(rows[k])), True
            if d < best:
                best, at = d, int(rows[k])
        return best, at

    def _bounds_at(self, qs: np.ndarray, bounds: SweepBounds) -> np.ndarray:
        """`bounds.lower_bounds` (m) at each row of qs (N, 4) rad."""
        if self._links is None:
            X_B = self._X_B_bodies(qs)
        else:
            frames = self._kin.link_transforms(qs)
            X_B = np.empty((len(qs), len(self._links), 4, 4))
            for b, (j, X_L_body) in enumerate(self._links):
                X_B[:, b] = X_L_body if j < 0 else frames[:, j] @ X_L_body
        X_WB = self._frame_B.CalcPoseInWorld(self.plant_context).GetAsMatrix4()
        bounds.set_still_poses(self._query_port.Eval(self.plant_context))
        return bounds.lower_bounds(X_WB @ X_B)

    def board_distance(self, q: np.ndarray, skip: tuple[str, ...] = ("peg",)) -> float:
        """Smallest signed distance (m, at most COLLISION_QUERY_M) between the board and the
        arm's collision geometries at q, those named in `skip` left out."""
        return float(self.board_distances(np.asarray(q, dtype=float)[None, :], skip)[0])

    def board_distances(self, qs: np.ndarray, skip: tuple[str, ...] = ("peg",)) -> np.ndarray:
        """`board_distance` at each row of qs (N, 4) rad: (N,) m."""
        with self._board_only(skip) as ask:
            return np.array([ask(q) for q in np.asarray(qs, dtype=float)])

    def _board_and_arm(self, skip: tuple[str, ...]) -> tuple[list, list]:
        """The board's collision geometries and the arm's but those named in `skip`."""
        name = self._inspector.GetName
        skipped = {f"{ARM_SCOPE}{s}" for s in skip}
        board = [i for i in self._proximity if name(i).startswith(BOARD_SCOPE)]
        return board, [i for i in self._proximity if name(i).startswith(ARM_SCOPE) and name(i) not in skipped]

    @contextmanager
    def _board_only(self, skip: tuple[str, ...]):
        """Yield `ask(q)`: the smallest signed distance (m, at most COLLISION_QUERY_M)
        between the board and the arm's geometries but `skip` at q. The pairs it does not
        read (the skipped geometries' and the car's) are filtered out of SceneGraph's query
        for the while (a transient collision filter), so it computes only the distances read."""
        board, arm = self._board_and_arm(skip)
        unread = [i for i in self._proximity if i not in board and i not in arm]
        declaration = CollisionFilterDeclaration().ExcludeBetween(GeometrySet(unread), GeometrySet(board))
        manager = self.scene_graph.collision_filter_manager(self.sg_context)
        transient = manager.ApplyTransient(declaration)
        board_ids = set(board)

        def ask(q: np.ndarray) -> float:  # what the filter leaves of the board's pairs it reads
            self._set_arm(q)
            query = self._query_port.Eval(self.plant_context)
            out = COLLISION_QUERY_M
            for p in query.ComputeSignedDistancePairwiseClosestPoints(COLLISION_QUERY_M):
                if p.id_A in board_ids or p.id_B in board_ids:
                    out = min(out, p.distance)
            return out

        try:
            yield ask
        finally:
            manager.RemoveDeclaration(transient)
