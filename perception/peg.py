"""The peg in the camera's own view: it rides in front of the camera, so where its image
falls says where the camera really sits relative to the tool."""

from __future__ import annotations

import cv2
import numpy as np

# The peg's colour in HSV (OpenCV: H 0-180): brass. Paint a real peg so, or change these.
PEG_HSV_LOW = (10, 90, 60)
PEG_HSV_HIGH = (35, 255, 255)
MIN_PEG_PIXELS = 150


def peg_mask(color: np.ndarray, low=PEG_HSV_LOW, high=PEG_HSV_HIGH) -> np.ndarray:
    """Pixels of the peg's colour (uint8 mask)."""
    hsv = cv2.cvtColor(color, cv2.COLOR_BGR2HSV)
    return cv2.inRange(hsv, np.array(low, np.uint8), np.array(high, np.uint8))


def peg_top(color: np.ndarray, low=PEG_HSV_LOW, high=PEG_HSV_HIGH) -> np.ndarray | None:
    """Image point (u, v) px of the top of the peg's silhouette (the far end's upper edge, in
    the default mount): the mean column of its first rows; None when not in view."""
    mask = peg_mask(color, low, high)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask)
    if n <= 1:
        return None
    k = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
    if stats[k, cv2.CC_STAT_AREA] < MIN_PEG_PIXELS:
        return None
    ys, xs = np.nonzero(labels == k)
    top = ys.min()
    rows = ys <= top + 1
    return np.array([float(xs[rows].mean()), float(top)])


def predicted_peg_top(
    X_EC: np.ndarray, intr, peg_radius_m: float, p_ET=(0.0, 0.0)
) -> tuple[np.ndarray, float]:
    """Where the model puts the top of the peg's silhouette (u, v px), and its depth (m):
    the highest image point of the peg's far end circle (in E's y-z plane, at the tool point)."""
    t = np.linspace(0.0, 2 * np.pi, 720, endpoint=False)
    pts_E = np.stack(
        [np.full_like(t, p_ET[0]), p_ET[1] + peg_radius_m * np.cos(t), peg_radius_m * np.sin(t)], 1
    )
    X_CE = np.linalg.inv(X_EC)
    pts_C = pts_E @ X_CE[:3, :3].T + X_CE[:3, 3]
    u = intr.fx * pts_C[:, 0] / pts_C[:, 2] + intr.cx
    v = intr.fy * pts_C[:, 1] / pts_C[:, 2] + intr.cy
    i = int(np.argmin(v))
    return np.array([u[i], v[i]]), float(pts_C[i, 2])


def camera_offset_from_peg(
    measured_uv: np.ndarray, X_EC: np.ndarray, intr, peg_radius_m: float
) -> np.ndarray:
    """The camera mount's offset (x, y in C, m) that explains where the peg is seen: a point
    fixed on the tool appears shifted by -offset * f / Z."""
    uv, z = predicted_peg_top(X_EC, intr, peg_radius_m)
    d = np.asarray(measured_uv, dtype=float) - uv
    return np.array([-d[0] * z / intr.fx, -d[1] * z / intr.fy, 0.0])
