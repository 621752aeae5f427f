"""The hole seen in a frame: the target detected, its depth giving the hole (or, from a
colour-only camera, the rings' known radii in the image), carried into the arm's base
frame B through the arm's angles. Lengths in m, angles in rad."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pegbot.perception.geometry import estimate_hole, to_base
from pegbot.perception.monocular import monocular_hole
from pegbot.perception.peg import peg_ignore_mask, peg_region
from pegbot.perception.target import Detection
from pegbot.planning.base_control import base_offsets


@dataclass
class Sighting:
    """The hole seen in one frame, in B (m) and in C, with the detection."""

    p_B: np.ndarray
    n_B: np.ndarray
    offset_m: float
    detection: Detection
    frame: object
    q: np.ndarray | None = None  # the arm's angles (rad) it was carried into B with
    sideways_m: float = 0.0  # a holonomic base's move to the left for the arm to insert (m)
    print_scale: float | None = None  # the rings' print over the board's, where one image fitted it


@dataclass
class HoleEstimate:
    """The hole as the measure phase settled on it: mouth p_B (m) and axis n_B (unit) in B,
    and the base's move for the arm to insert (`base_offsets`, m): along its path, and (a
    holonomic base) to the left."""

    p_B: np.ndarray
    n_B: np.ndarray
    offset_m: float
    sideways_m: float = 0.0


_REGIONS: dict = {}
_BOARD: list = []


def packaged_board():
    """The packaged board (`load_board()`), read once."""
    if not _BOARD:
        from pegbot.models.board import load_board

        _BOARD.append(load_board())
    return _BOARD[0]


def board_as_seen(board, print_scales):
    """`board` (None: the packaged one) with its rings as the sightings found them printed:
    the median of their fitted scales (`hole_seen`); as it is where none fitted one."""
    board = board or packaged_board()
    return board.printed_at(float(np.median(print_scales))) if len(print_scales) else board


def hole_seen(target, frame, params, ignore=None, board=None):
    """The hole in C (a HoleEstimate, or None) where `target` was found in `frame`: from the
    frame's depth image where its camera gives one (the pixels `ignore` left out), else from
    the rings' known radii (`board`'s; default: the packaged board) in the colour image
    (`monocular_hole`; a station's frames come rectified: robot_io.rectify), the rings'
    print scale fitted too where the drilled rim is in view (its radius is true: no printer
    scales it)."""
    if frame.depth_m is not None:
        return estimate_hole(target, frame.depth_m, params.camera.intrinsics, ignore)
    return monocular_hole(target, params.camera.intrinsics, board or packaged_board(), fit_print=True)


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


def sight_frame(frame, servo_echo, detector, params, kin, min_confidence: float, board=None):
    """(detection, Sighting or None): the target detected in `frame` and, when it is found
    with `min_confidence` and the hole is seen (`hole_seen`, `board`'s rings), the hole
    carried into B through the arm's angles `servo_echo()` (rad, read after the detection,
    as the mission does). The mission's and the replay's sighting."""
    ignore = peg_ignore_mask(
        frame.color, region=peg_region_of(params)
    )  # the arm's own peg may stand in front of the board
    det = detector.detect(frame.color, ignore)
    if not det.found or det.target.confidence < min_confidence:
        return det, None
    hole = hole_seen(det.target, frame, params, ignore, board)
    if hole is None:
        return det, None
    q = servo_echo()
    p_B, n_B = to_base(hole.p_C, hole.n_C, kin.fk(q), params.camera.X_EC)
    try:
        offset, sideways = base_offsets(p_B, n_B, params.base_control)
    except ValueError:
        return det, None
    return det, Sighting(p_B, n_B, offset, det, frame, q, sideways, hole.print_scale)


def hole_from_sightings(p_B, n_B, base_control) -> tuple[HoleEstimate, float]:
    """The measure phase's estimate from its sightings' mouths p_B (m) and axes n_B in B:
    the median mouth, the mean axis, the base's move to it (`base_offsets` by the robot's
    `base_control`); and the sightings' spread about it (m)."""
    p = np.median(np.array(p_B), axis=0)
    n = np.mean(np.array(n_B), axis=0)
    n /= np.linalg.norm(n)
    spread = float(np.max(np.linalg.norm(np.array(p_B) - p, axis=1)))
    return HoleEstimate(p, n, *base_offsets(p, n, base_control)), spread
