"""The hole seen in a frame: the target detected, its depth giving the hole, carried into
the arm's base frame B through the arm's angles. Lengths in m, angles in rad."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pegbot.perception.geometry import estimate_hole, to_base
from pegbot.perception.peg import peg_ignore_mask, peg_region
from pegbot.perception.target import Detection
from pegbot.planning.base_control import along_path_offset


@dataclass
class Sighting:
    """The hole seen in one frame, in B (m) and in C, with the detection."""

    p_B: np.ndarray
    n_B: np.ndarray
    offset_m: float
    detection: Detection
    frame: object
    q: np.ndarray | None = None  # the arm's angles (rad) it was carried into B with


@dataclass
class HoleEstimate:
    """The hole as the measure phase settled on it: mouth p_B (m) and axis n_B (unit) in B,
    and its offset along the car's path (m)."""

    p_B: np.ndarray
    n_B: np.ndarray
    offset_m: float


_REGIONS: dict = {}


def peg_region_of(params) -> np.ndarray:
    """`peg_region` of the robot `params` (its camera mount, intrinsics and tool), made once
    per mount: where the mission looks for its own peg in a frame."""
    cam, tool = params.camera, params.tool
    key = (cam.X_EC.tobytes(), cam.intrinsics, tool)
    if key not in _REGIONS:
        if len(_REGIONS) > 16:
            _REGIONS.clear()
        _REGIONS[key] = peg_region(cam.X_EC, cam.intrinsics, tool)
    return _REGIONS[key]


def sight_frame(frame, servo_echo, detector, params, kin, min_confidence: float):
    """(detection, Sighting or None): the target detected in `frame` and, when it is found
    with `min_confidence` and its depth gives the hole, the hole carried into B through the
    arm's angles `servo_echo()` (rad, read after the detection, as the mission does). The
    mission's and the replay's sighting."""
    ignore = peg_ignore_mask(
        frame.color, region=peg_region_of(params)
    )  # the arm's own peg may stand in front of the board
    det = detector.detect(frame.color, ignore)
    if not det.found or det.target.confidence < min_confidence or frame.depth_m is None:
        return det, None
    hole = estimate_hole(det.target, frame.depth_m, params.camera.intrinsics, ignore)
    if hole is None:
        return det, None
    q = servo_echo()
    p_B, n_B = to_base(hole.p_C, hole.n_C, kin.fk(q), params.camera.X_EC)
    try:
        offset = along_path_offset(p_B, n_B)
    except ValueError:
        return det, None
    return det, Sighting(p_B, n_B, offset, det, frame, q)


def hole_from_sightings(p_B, n_B) -> tuple[HoleEstimate, float]:
    """The measure phase's estimate from its sightings' mouths p_B (m) and axes n_B in B:
    the median mouth, the mean axis; and the sightings' spread about it (m)."""
    p = np.median(np.array(p_B), axis=0)
    n = np.mean(np.array(n_B), axis=0)
    n /= np.linalg.norm(n)
    spread = float(np.max(np.linalg.norm(np.array(p_B) - p, axis=1)))
    return HoleEstimate(p, n, along_path_offset(p, n)), spread
