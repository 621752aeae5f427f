"""The search pose of a new arm: one from which its camera sees every hole of the task's
range whole (`RobotParams.task`: the packaged robot's board 0.22-0.28 m from the path, the
hole 0.12-0.23 m above the floor):
the packaged search pose's angles where they do, else the pose that puts the camera where
the packaged arm's is. Angles in rad, lengths in m, image margins in px."""

from __future__ import annotations

import numpy as np

from pegbot.models import RobotParams
from pegbot.planning.exceptions import PlanningError
from pegbot.planning.kinematics import ArmKinematics

RING_RADIUS_M = 0.0245  # the outer ring's outer edge (m): what must be in view around the hole


def task_holes_B(params: RobotParams) -> np.ndarray:
    """(4, 3): the task range's corner holes in B (m), abreast of the yaw axis on its right."""
    deck, task = float(params.p_CarB[2]), params.task
    return np.array([[0.0, -lat, h - deck] for lat in task.lateral_m for h in task.height_m])


def _margins_px(params: RobotParams, q: np.ndarray) -> np.ndarray:
    """Per task corner: the distance (px) from the image's border to its rings at joint
    angles q (negative: cut off; -inf: nearer than the depth's minimum range)."""
    intr = params.camera.intrinsics
    X_CB = np.linalg.inv(camera_pose(params, q))
    p_C = task_holes_B(params) @ X_CB[:3, :3].T + X_CB[:3, 3]
    uv = intr.project(p_C)
    ring = RING_RADIUS_M * intr.fx / p_C[:, 2]
    w, h = intr.size
    border = np.minimum.reduce([uv[:, 0], w - uv[:, 0], uv[:, 1], h - uv[:, 1]]) - ring
    return np.where(p_C[:, 2] < params.camera.depth_min_m, -np.inf, border)


def view_margin_px(params: RobotParams, q: np.ndarray, tilts_rad=(0.0,)) -> float:
    """The smallest over the task's corner holes of the best margin (px) over the search's
    wrist tilts (rad, added to q's wrist): every corner is whole in view in some tilt when
    positive."""
    q = np.asarray(q, float)
    per_tilt = [_margins_px(params, q + [0.0, 0.0, 0.0, t]) for t in tilts_rad]
    return float(np.min(np.max(per_tilt, axis=0)))


def search_pose(params: RobotParams, reference: RobotParams, tilts_rad=(0.0,)) -> tuple[np.ndarray, float]:
    """A search pose for `params`' arm (rad) and its view margin (px, view_margin_px over
    the search's wrist `tilts_rad`): `reference`'s home angles where this arm sees the whole
    task range from them, else the camera-matched pose (matched_search_pose), whichever
    sees it with the larger margin. PlanningError when neither sees it."""
    candidates = [np.asarray(reference.home_q, float)]
    try:
        candidates.append(matched_search_pose(params, reference))
    except PlanningError:
        pass
    inside = [q for q in candidates if params.limits.contains(q)]
    scored = [(view_margin_px(params, q, tilts_rad), q) for q in inside]
    if scored and scored[0][0] > 0.0:
        return scored[0][1], scored[0][0]
    if not scored or max(m for m, _ in scored) <= 0.0:
        best = max((m for m, _ in scored), default=float("nan"))
        raise PlanningError(
            f"from neither the packaged search pose nor the camera-matched one does this arm's camera "
            f"see every hole of the task's range (best margin {best:.0f} px); set [arm] home_q in "
            "robot.toml to a pose from which it does"
        )
    margin, q = max(scored, key=lambda s: s[0])
    return q, margin


def camera_pose(params: RobotParams, q: np.ndarray) -> np.ndarray:
    """X_BC (4x4): the camera frame C in B at joint angles q (rad)."""
    return ArmKinematics.from_params(params).fk(np.asarray(q, float)) @ params.camera.X_EC


def matched_search_pose(params: RobotParams, reference: RobotParams) -> np.ndarray:
    """Joint angles (rad) that put `params`' camera where `reference`'s is at its home pose:
    its position (m, in B) and its optical axis; the yaw and the tool's pitch as there, the
    IK branch nearest the reference's folded pose. PlanningError (with what to do) when
    this arm cannot hold its camera there within its joint limits."""
    q_ref = np.asarray(reference.home_q, float)
    X_BC = camera_pose(reference, q_ref)
    kin_ref = ArmKinematics.from_params(reference)
    kin = ArmKinematics.from_params(params)
    phi = float(kin_ref.pitch(q_ref))
    # E's pose from C's: the same rotation where the mounts' rotations agree
    X_BE = X_BC @ np.linalg.inv(params.camera.X_EC)
    try:
        q = kin.ik(X_BE[:3, 3], phi, q_ref).q
    except PlanningError as e:
        raise PlanningError(
            f"this arm cannot hold its camera at the packaged search pose's view ({e}); set "
            "[arm] home_q in robot.toml to a folded pose from which the camera sees the board's range"
        ) from None
    return q
