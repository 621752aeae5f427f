"""The peg in the camera's own view: it rides in front of the camera, so where its image
falls says where the camera really sits relative to the tool."""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from pegbot.perception.geometry import back_project

# The peg's colour in HSV (OpenCV: H 0-180): brass. Paint a real peg so, or change these.
PEG_HSV_LOW = (10, 90, 60)
PEG_HSV_HIGH = (45, 255, 255)
MIN_PEG_PIXELS = 150
MIN_DEPTH_POINTS = 100  # fewer peg points with depth than this: the image alone
FIT_ITERATIONS = 10
TRIM_M = 0.0015  # depth points this far off the fitted surface are dropped (m)
END_FACE_MARGIN_M = (
    0.004  # depth points this near the peg's near end are its end face (m; the mount may be 3 mm off)
)


def peg_mask(color: np.ndarray, low=PEG_HSV_LOW, high=PEG_HSV_HIGH) -> np.ndarray:
    """Pixels of the peg's colour (uint8 mask)."""
    hsv = cv2.cvtColor(color, cv2.COLOR_BGR2HSV)
    return cv2.inRange(hsv, np.array(low, np.uint8), np.array(high, np.uint8))


def peg_ignore_mask(
    color: np.ndarray,
    margin_px: int = 3,
    low=PEG_HSV_LOW,
    high=PEG_HSV_HIGH,
    region: np.ndarray | None = None,
) -> np.ndarray:
    """Pixels (H, W bool) of the peg, grown by `margin_px`: what the target's detection and
    the board's depth must leave out when the peg is in front of the board. With `region`
    (H, W bool, `peg_region`), the peg's silhouette there (`peg_silhouette`): a wooden
    desk's grain elsewhere in view stays in (the grey bands left between its ignored
    streaks were taken for rings), and the peg's side a lamp burns white is left out."""
    mask = peg_mask(color, low, high)
    if region is not None:
        mask = peg_silhouette(color, region, low, high).view(np.uint8)
    k = 2 * margin_px + 1
    return cv2.dilate(mask, np.ones((k, k), np.uint8)) > 0


# A pixel whose every channel is at least this (grey, 0-255) is burnt white: a lamp overhead
# washes the peg's painted side out to the sensor's ceiling, where only its end keeps its colour.
PEG_WASHED_GREY = 230


def peg_silhouette(color: np.ndarray, region: np.ndarray, low=PEG_HSV_LOW, high=PEG_HSV_HIGH) -> np.ndarray:
    """The peg in `color` (H, W bool) within `region` (`peg_region`): its colour, and the
    burnt-white pixels (PEG_WASHED_GREY) joined to it, its side under a lamp."""
    colour = (peg_mask(color, low, high) > 0) & region
    washed = (color.min(axis=2) >= PEG_WASHED_GREY) & region
    if not colour.any() or not washed.any():
        return colour
    _, labels = cv2.connectedComponents((colour | washed).view(np.uint8), connectivity=8)
    keep = np.unique(labels[colour])
    return np.isin(labels, keep[keep > 0])


# How far (m, across the view at the peg's nearest point) the peg may appear from where the
# model puts it: the camera's mount error on the tool (the eval draws up to 3 mm) and more.
PEG_REGION_MARGIN_M = 0.005


def peg_region(X_EC: np.ndarray, intr, tool, margin_m: float = PEG_REGION_MARGIN_M) -> np.ndarray:
    """Where the peg can appear in the image (H, W bool): the silhouette the model gives
    the peg (its two end circles, `tool`'s radius and length back from the tool point, seen
    through X_EC and `intr`), grown by `margin_m` (m) at the peg's nearest depth."""
    t = np.linspace(0.0, 2 * np.pi, 72, endpoint=False)
    ends = [
        np.stack(
            [np.full_like(t, x), tool.p_ET[1] + tool.peg_radius_m * np.cos(t), tool.peg_radius_m * np.sin(t)],
            1,
        )
        for x in (tool.p_ET[0], tool.p_ET[0] - tool.peg_length_m)
    ]
    X_CE = np.linalg.inv(X_EC)
    pts_C = np.concatenate(ends) @ X_CE[:3, :3].T + X_CE[:3, 3]
    pts_C = pts_C[pts_C[:, 2] > 1e-3]
    region = np.zeros((intr.height, intr.width), np.uint8)
    if len(pts_C) == 0:
        return region > 0
    grow_px = intr.fx * margin_m / float(pts_C[:, 2].min())
    a = np.linspace(0.0, 2 * np.pi, 16, endpoint=False)
    ring = grow_px * np.stack([np.cos(a), np.sin(a)], 1)
    uv = (intr.project(pts_C)[:, None, :] + ring[None]).reshape(-1, 2)
    hull = cv2.convexHull(np.round(np.clip(uv, -1e4, 1e4)).astype(np.int32))
    cv2.fillConvexPoly(region, hull, 1)
    return region > 0


# The peg rides within this of its camera (m): a component of the peg's colour whose depth
# returns lie beyond it is something else of that colour (a wooden desk below the board).
PEG_FAR_M = 0.3


def _near(z: np.ndarray) -> bool:
    """Whether a component's depth returns `z` (m, 0 where none) put it within PEG_FAR_M
    of the camera, or it has none (the D435i returns nothing nearer than its Min-Z)."""
    z = z[z > 0]
    return z.size == 0 or bool(np.median(z) < PEG_FAR_M)


def _peg_component(
    color: np.ndarray, low, high, depth_m: np.ndarray | None = None, region: np.ndarray | None = None
) -> np.ndarray | None:
    """The largest component of the peg's colour (bool mask), within `region` if given;
    with `depth_m` (m), the largest near the camera (`_near`)."""
    mask = peg_mask(color, low, high)
    if region is not None:
        mask = np.where(region, mask, 0).astype(np.uint8)
    n, labels, stats, _ = cv2.connectedComponentsWithStats(mask)
    for k in 1 + np.argsort(-stats[1:, cv2.CC_STAT_AREA], kind="stable"):
        if stats[k, cv2.CC_STAT_AREA] < MIN_PEG_PIXELS:
            return None
        component = labels == k
        if depth_m is None or _near(depth_m[component]):
            return component
    return None


@dataclass(frozen=True)
class PegView:
    """The peg in one frame: its silhouette's top (u, v) px and its surface points in C (m),
    from the depth image (empty without depth)."""

    top_uv: np.ndarray
    points_C: np.ndarray


def _grown_by_depth(peg: np.ndarray, depth_m: np.ndarray, near_m: float) -> np.ndarray:
    """The peg's colour component and the pixels nearer than `near_m` (m) joined to it: the
    parts of the peg whose colour a light washed out (a lamp overhead burns its top white)."""
    near = (depth_m > 0) & (depth_m < near_m)
    if not near.any():
        return peg
    union = (peg | near).view(np.uint8)
    _, labels = cv2.connectedComponents(union, connectivity=8)
    keep = np.unique(labels[peg])
    return np.isin(labels, keep[keep > 0])


def observe_peg(
    color: np.ndarray,
    depth_m: np.ndarray | None,
    intr,
    low=PEG_HSV_LOW,
    high=PEG_HSV_HIGH,
    near_m: float | None = None,
    region: np.ndarray | None = None,
):
    """The peg's silhouette top and, where the depth image has a return, its surface points;
    None when the peg is not in view. With `near_m` (m) and depth, the silhouette takes in
    what is nearer than that and joined to the peg's colour (`_grown_by_depth`); with
    `region` (`peg_region`), only the peg's colour there (a wall of its hue under warm
    light joins it otherwise), and the burnt-white pixels there joined to it (nearer than
    the D435i's Min-Z, a lamp-lit side has no depth to grow by)."""
    peg = _peg_component(color, low, high, depth_m, region)
    if peg is None:
        return None
    if near_m is not None and depth_m is not None:
        peg = _grown_by_depth(peg, depth_m, near_m)
    if region is not None:
        washed = (color.min(axis=2) >= PEG_WASHED_GREY) & region
        _, labels = cv2.connectedComponents((peg | washed).view(np.uint8), connectivity=8)
        keep = np.unique(labels[peg])
        peg = np.isin(labels, keep[keep > 0])
    ys, xs = np.nonzero(peg)
    top = ys.min()
    top_uv = np.array([float(xs[ys == top].mean()), float(top) - 0.5])
    points = np.zeros((0, 3))
    if depth_m is not None:
        z = depth_m[ys, xs]
        ok = z > 0
        points = back_project(xs[ok], ys[ok], z[ok], intr)
    return PegView(top_uv, points)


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
    uv = intr.project(pts_C)
    i = int(np.argmin(uv[:, 1]))
    return uv[i], float(pts_C[i, 2])


def _shifted(X_EC: np.ndarray, offset_C: np.ndarray) -> np.ndarray:
    X = X_EC.copy()
    X[:3, 3] += X_EC[:3, :3] @ offset_C
    return X


def _axis_offset_from_depth(
    points_C: np.ndarray, X_EC: np.ndarray, peg_radius_m: float, p_ET, peg_length_m: float | None
) -> np.ndarray:
    """The camera offset's part across the peg's axis (in C, m) that puts the measured
    surface points on the model's cylinder: a circle fit of known radius in the plane
    across the axis, trimmed of points off the surface. With `peg_length_m`, points on the
    peg's near end face (seen from behind) are left out: they are not on the cylinder."""
    R_EC, p_EC = X_EC[:3, :3], X_EC[:3, 3]
    a = R_EC.T @ np.array([1.0, 0.0, 0.0])  # the peg's axis in C
    b1 = np.cross(a, [0.0, 0.0, 1.0])
    b1 /= np.linalg.norm(b1)
    b2 = np.cross(a, b1)
    B = np.stack([b1, b2])  # (2, 3): coordinates across the axis
    axis_C = R_EC.T @ (np.array([p_ET[0], p_ET[1], 0.0]) - p_EC)  # a point on the model's axis
    c0 = B @ axis_C
    if peg_length_m is not None:
        s = (points_C - axis_C) @ a  # along the axis from the tip (m, < 0 toward the camera)
        side = s > -peg_length_m + END_FACE_MARGIN_M
        if side.sum() >= MIN_DEPTH_POINTS:
            points_C = points_C[side]
    Q = points_C @ B.T
    c = c0.copy()
    keep = np.ones(len(Q), bool)
    for _ in range(FIT_ITERATIONS):
        d = Q - c
        rho = np.linalg.norm(d, axis=1)
        res = rho - peg_radius_m
        # the circle may still be a mount offset (or a step's overshoot) away: trim about
        # the median, never about zero, so that a step too far does not lose every point
        med = float(np.median(res))
        mad = float(np.median(np.abs(res - med)))
        keep = np.abs(res - med) < max(TRIM_M, 3 * 1.4826 * mad)
        J = -d[keep] / np.maximum(rho[keep], 1e-9)[:, None]  # d res / d c
        c = c - np.linalg.lstsq(J, res[keep], rcond=None)[0]
    # the measured peg is the model's shifted by -offset: c = c0 - B offset
    return B.T @ (c0 - c)


def camera_offset_from_peg(
    view, X_EC: np.ndarray, intr, peg_radius_m: float, p_ET=(0.0, 0.0), peg_length_m: float | None = None
) -> np.ndarray:
    """The camera mount's offset (in C, m) that explains how the peg is seen.

    `view` is a PegView (or just the silhouette's top (u, v) px). With depth (the D435i's
    424x240 profile sees the peg, 108-126 mm away, beyond its 105 mm Min-Z), the surface
    points give the offset across the peg's axis and the silhouette's top (the tip's rim)
    its part along the axis: all three components. Without depth, the top alone gives the
    (x, y) offset, taken as a shift across the optical axis (a point fixed on the tool
    appears shifted by -offset * f / Z)."""
    if not isinstance(view, PegView):
        view = PegView(np.asarray(view, dtype=float), np.zeros((0, 3)))
    if len(view.points_C) < MIN_DEPTH_POINTS:
        uv, z = predicted_peg_top(X_EC, intr, peg_radius_m, p_ET)
        d = view.top_uv - uv
        return np.array([-d[0] * z / intr.fx, -d[1] * z / intr.fy, 0.0])
    across = _axis_offset_from_depth(view.points_C, X_EC, peg_radius_m, p_ET, peg_length_m)
    a = X_EC[:3, :3].T @ np.array([1.0, 0.0, 0.0])
    lam = 0.0
    h = 1e-4
    for _ in range(3):  # Gauss-Newton on the shift along the axis, against the silhouette's top
        uv0, _ = predicted_peg_top(_shifted(X_EC, across + lam * a), intr, peg_radius_m, p_ET)
        uv1, _ = predicted_peg_top(_shifted(X_EC, across + (lam + h) * a), intr, peg_radius_m, p_ET)
        g = (uv1 - uv0) / h
        lam += float(g @ (view.top_uv - uv0) / (g @ g))
    return across + lam * a
