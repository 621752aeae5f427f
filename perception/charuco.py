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


# The print's scale is read off corners whose depth is this many returns or more within
# DEPTH_WINDOW_PX of the corner (its median taken), at least MIN_SCALE_CORNERS of them.
DEPTH_WINDOW_PX = 2
MIN_DEPTH_RETURNS = 5
MIN_SCALE_CORNERS = 12


@dataclass(frozen=True)
class PrintedScale:
    """The board's print against its file: `scale` (printed over nominal size), the fit's
    RMS residual (m) and the corners it used."""

    scale: float
    rms_m: float
    corners: int


def similarity(a: np.ndarray, b: np.ndarray) -> tuple[float, np.ndarray, np.ndarray]:
    """(s, R, t) minimising the squared misses of b ~ s R a + t (points (N, 3); Umeyama's
    closed form)."""
    ma, mb = a.mean(axis=0), b.mean(axis=0)
    A, B = a - ma, b - mb
    U, S, Vt = np.linalg.svd(B.T @ A / len(a))
    D = np.eye(3)
    D[2, 2] = np.sign(np.linalg.det(U @ Vt))
    R = U @ D @ Vt
    s = float(np.trace(np.diag(S) @ D) / (np.sum(A**2) / len(a)))
    return s, R, mb - s * R @ ma


def printed_scale(view: CharucoView, depth_m: np.ndarray, intr, spec: CharucoSpec) -> PrintedScale | None:
    """How large the board in `view` was printed against `spec`: its corners carried into
    the camera frame by the depth image (m, aligned to the colour image; each corner the
    median of its neighbourhood's returns) and matched to the board's own corners by a
    similarity (`similarity`); None with fewer than MIN_SCALE_CORNERS corners with depth."""
    K = spec.corners_K()
    pts_C, pts_K = [], []
    h, w = depth_m.shape
    r = DEPTH_WINDOW_PX
    for i, (u, v) in zip(view.ids, view.corners_px, strict=True):
        x0, y0 = int(round(u)), int(round(v))
        patch = depth_m[max(0, y0 - r) : min(h, y0 + r + 1), max(0, x0 - r) : min(w, x0 + r + 1)]
        z = patch[patch > 0]
        if z.size < MIN_DEPTH_RETURNS:
            continue
        z = float(np.median(z))
        pts_C.append([(u - intr.cx) / intr.fx * z, (v - intr.cy) / intr.fy * z, z])
        pts_K.append(K[i])
    if len(pts_C) < MIN_SCALE_CORNERS:
        return None
    a, b = np.asarray(pts_K), np.asarray(pts_C)
    s, R, t = similarity(a, b)
    rms = float(np.sqrt(np.mean(np.sum((b - (s * a @ R.T + t)) ** 2, axis=1))))
    return PrintedScale(s, rms, len(a))


__all__ = ["MIN_CORNERS", "CharucoFinder", "CharucoView", "PrintedScale", "printed_scale", "similarity"]


# A lens's calibration needs the board across the image: views with this many corners or
# more, at least MIN_INTRINSIC_VIEWS of them
MIN_INTRINSIC_CORNERS = 12
MIN_INTRINSIC_VIEWS = 6


@dataclass(frozen=True)
class Intrinsics:
    """A camera's intrinsics from ChArUco views: K (3x3, px), OpenCV's distortion k1 k2 p1
    p2 k3, the reprojection's RMS (px) and the views and corners it used."""

    K: np.ndarray
    distortion: np.ndarray
    rms_px: float
    views: int
    corners: int

    def to_camera_table(self, size: tuple[int, int]) -> dict:
        """robot.toml's [camera] keys (px; the distortion unitless) for an image of `size`."""
        w, h = size
        return {
            "width": int(w),
            "height": int(h),
            "fx": float(self.K[0, 0]),
            "fy": float(self.K[1, 1]),
            "cx": float(self.K[0, 2]),
            "cy": float(self.K[1, 2]),
            "distortion": [float(x) for x in self.distortion],
        }


def calibrate_intrinsics(views: list[CharucoView], spec: CharucoSpec, size: tuple[int, int]) -> Intrinsics:
    """The intrinsics and lens distortion (OpenCV's five coefficients) that put the board's
    corners where `views` saw them in images of `size` (width, height px): OpenCV's
    calibrateCamera on the views with MIN_INTRINSIC_CORNERS or more. ValueError with fewer
    than MIN_INTRINSIC_VIEWS such views."""
    used = [v for v in views if len(v) >= MIN_INTRINSIC_CORNERS]
    if len(used) < MIN_INTRINSIC_VIEWS:
        raise ValueError(
            f"{len(used)} views with {MIN_INTRINSIC_CORNERS} or more corners: a lens needs "
            f"{MIN_INTRINSIC_VIEWS}, the board seen across the image from several angles"
        )
    corners_K = spec.corners_K()
    obj = [corners_K[v.ids].astype(np.float32) for v in used]
    img = [v.corners_px.astype(np.float32) for v in used]
    rms, K, D, _, _ = cv2.calibrateCamera(obj, img, tuple(int(s) for s in size), None, None)
    return Intrinsics(K, D.ravel()[:5], float(rms), len(used), int(sum(len(v) for v in used)))
