"""The ChArUco calibration board in a colour image: its chessboard corners, identified by
the ArUco markers around them and refined to sub-pixel precision (OpenCV's
`cv2.aruco.CharucoDetector`)."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pegbot.models.charuco import CharucoSpec

MIN_CORNERS = 6  # fewer corners than this: no view of the board
MIN_LINES = 2  # ... nor corners on fewer rows or columns than this


@dataclass(frozen=True)
class CharucoView:
    """The corners seen in one image: their ids (N,) (OpenCV's corner index) and image
    points (N, 2) px."""

    ids: np.ndarray
    corners_px: np.ndarray

    def __len__(self) -> int:
        return len(self.ids)


class CharucoFinder:
    """Finds the board of `spec` in BGR images (one detector, built once)."""

    def __init__(self, spec: CharucoSpec, min_corners: int = MIN_CORNERS):
        self.spec = spec
        self.min_corners = int(min_corners)
        self._detector = cv2.aruco.CharucoDetector(spec.cv_board())

    def find(self, color: np.ndarray) -> CharucoView | None:
        """The corners in `color` (H, W, 3 BGR uint8), or None with fewer than `min_corners`
        or all on one row or column of the board."""
        grey = cv2.cvtColor(color, cv2.COLOR_BGR2GRAY) if color.ndim == 3 else color
        corners, ids, _, _ = self._detector.detectBoard(grey)
        if ids is None or len(ids) < self.min_corners:
            return None
        # corners along one row or column do not pin the board's pose: no view
        cols = ids.ravel() % (self.spec.squares_x - 1)
        rows = ids.ravel() // (self.spec.squares_x - 1)
        if min(len(set(cols.tolist())), len(set(rows.tolist()))) < MIN_LINES:
            return None
        order = np.argsort(ids.ravel())
        return CharucoView(ids.ravel()[order].astype(int), corners.reshape(-1, 2)[order].astype(float))


__all__ = ["MIN_CORNERS", "CharucoFinder", "CharucoView"]
