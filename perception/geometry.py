"""The hole in 3-D: back-projection, a robust plane fit of the board around the hole, and
the change of frame into the arm's base. Pixels in px, depth and positions in m.

The hole itself has no valid depth (a RealSense reports 0 there), so the depth comes from
the board: a plane fitted to the ring area gives both the distance and the board's normal,
which is the hole's axis. The hole's position is where the ray through the target's
centre meets that plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from pegbot.models import CameraIntrinsics
from pegbot.perception.target import Target

RANSAC_ITERATIONS = 60
INLIER_TOL_M = 0.002
MAX_PLANE_POINTS = 4000  # a random subset of the ring area's depths is fitted


@dataclass(frozen=True)
class HoleEstimate:
    """Hole mouth p_C (m) and unit axis n_C (into the board) in the camera frame, with the
    plane fit's inlier share and its RMS residual (m); `print_scale`, the rings' print over
    the board's figures where one image fitted it (`monocular_hole`), else None."""

    p_C: np.ndarray
    n_C: np.ndarray
    inlier_share: float
    rms_m: float
    n_points: int
    print_scale: float | None = None


def back_project(u, v, depth_m, intr: CameraIntrinsics) -> np.ndarray:
    """X_c = (u - cx) Z / fx, Y_c = (v - cy) Z / fy, Z_c = Z: points (..., 3) in C (m)."""
    u, v, z = np.broadcast_arrays(np.asarray(u, float), np.asarray(v, float), np.asarray(depth_m, float))
    return np.stack([(u - intr.cx) * z / intr.fx, (v - intr.cy) * z / intr.fy, z], axis=-1)


def fit_plane(
    points: np.ndarray, rng: np.random.Generator | None = None
) -> tuple[np.ndarray, float, np.ndarray]:
    """Robust plane n.x = d through (N, 3) points: RANSAC, then least squares on the inliers.
    Returns (n, d, inlier mask), n pointing away from the camera (n_z > 0)."""
    rng = rng or np.random.default_rng(0)
    P = np.asarray(points, dtype=float)
    n_pts = len(P)
    # every hypothesis at once: a triple with a repeated point has no normal and drops out
    a, b, c = P[rng.integers(0, n_pts, size=(3, RANSAC_ITERATIONS))]
    N = np.cross(b - a, c - a)
    norm = np.linalg.norm(N, axis=1)
    ok = norm >= 1e-12
    if ok.any():
        N = N[ok] / norm[ok, None]
        offset = np.einsum("ij,ij->i", N, a[ok])
        dist = N @ P.T  # (hypotheses, points)
        dist -= offset[:, None]
        counts = np.count_nonzero(np.abs(dist, out=dist) < INLIER_TOL_M, axis=1)
        k = int(np.argmax(counts))  # the first of the best, as a sequential RANSAC keeps
        inl = np.abs(P @ N[k] - offset[k]) < INLIER_TOL_M
    else:
        inl = np.ones(n_pts, bool)
    for _ in range(2):
        Q = P[inl]
        centroid = Q.mean(axis=0)
        _, _, vt = np.linalg.svd(Q - centroid, full_matrices=False)
        n = vt[-1]
        if n[2] < 0:
            n = -n
        d = float(n @ centroid)
        res = np.abs(P @ n - d)
        scale = max(INLIER_TOL_M, 3.0 * 1.4826 * np.median(res[inl]))
        inl = res < scale
    return n, d, inl


def estimate_hole(
    target: Target, depth_m: np.ndarray, intr: CameraIntrinsics, ignore: np.ndarray | None = None
) -> HoleEstimate | None:
    """Hole mouth and axis from the depth image (m; 0 = no return) over the ring area,
    leaving out the pixels where `ignore` (H, W bool) is set. None when too few valid depths
    lie there."""
    u0, v0 = target.uv
    r_in = 0.5 * target.radii_px[0]
    r_out = 1.35 * target.radii_px[-1]
    H, W = depth_m.shape
    x0, x1 = int(max(0, u0 - r_out)), int(min(W, u0 + r_out + 1))
    y0, y1 = int(max(0, v0 - r_out)), int(min(H, v0 + r_out + 1))
    vv, uu = np.mgrid[y0:y1, x0:x1]
    z = depth_m[y0:y1, x0:x1]
    rr = np.hypot(uu - u0, vv - v0)
    sel = (rr >= r_in) & (rr <= r_out) & (z > 0) & np.isfinite(z)
    if ignore is not None:
        sel &= ~ignore[y0:y1, x0:x1]
    if sel.sum() < 50:
        return None
    pts = back_project(uu[sel], vv[sel], z[sel], intr)
    if len(pts) > MAX_PLANE_POINTS:
        pts = pts[np.random.default_rng(1).choice(len(pts), MAX_PLANE_POINTS, replace=False)]
    n, d, inl = fit_plane(pts)
    ray = back_project(u0, v0, 1.0, intr)
    p_C = ray * (d / float(n @ ray))
    rms = float(np.sqrt(np.mean((pts[inl] @ n - d) ** 2)))
    return HoleEstimate(p_C, n, float(inl.mean()), rms, int(len(pts)))


# An edge whose radius on the board is within this share of the hole's is the hole's own
# (drilled, never scaled by the printer)
HOLE_EDGE_SHARE = 1.25


POINTS_PER_EDGE = 72  # points taken on each fitted edge ellipse


def ellipse_points(ellipse, n: int = POINTS_PER_EDGE) -> tuple[np.ndarray, np.ndarray]:
    """(u, v) px of `n` points evenly round an OpenCV ellipse ((cx, cy), (w, h), angle deg)."""
    (cx, cy), (w, h), angle = ellipse
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    a = np.radians(angle)
    x, y = 0.5 * w * np.cos(t), 0.5 * h * np.sin(t)
    return cx + x * np.cos(a) - y * np.sin(a), cy + x * np.sin(a) + y * np.cos(a)


def board_edge_radii(board) -> np.ndarray:
    """The board's edges' radii (m) as printed, smallest first: the hole's rim, then each
    ring's inner and outer edge."""
    w = board.ring_width_m / 2
    rings = [r + k * w for r in board.ring_centre_radii_m for k in (-1.0, 1.0)]
    return np.sort([board.hole_radius_m, *rings])


def edge_radii_m(target: Target, hole: HoleEstimate, intr: CameraIntrinsics) -> np.ndarray:
    """The radius (m) on the board's plane (`hole`'s) of each of the target's fitted edge
    ellipses: POINTS_PER_EDGE points of each carried along their rays onto the plane, their
    mean distance from the hole's mouth. Sorted, smallest first."""
    out = []
    for ellipse in target.ellipses:
        u, v = ellipse_points(ellipse)
        rays = back_project(u, v, 1.0, intr)
        d = float(hole.n_C @ hole.p_C)
        P = rays * (d / (rays @ hole.n_C))[:, None]
        out.append(float(np.mean(np.linalg.norm(P - hole.p_C, axis=1))))
    return np.sort(np.asarray(out))


def ring_print_scale(
    target: Target, hole: HoleEstimate, intr: CameraIntrinsics, board
) -> tuple[float, int] | None:
    """How large the rings were printed against `board`'s (printed over nominal), from the
    edges' radii on the plane (`edge_radii_m`): each printed edge (not the hole's) matched
    to the board's nearest edge at the outermost edge's scale, the median of their ratios;
    and the edges used. None without a printed edge."""
    radii = edge_radii_m(target, hole, intr)
    radii = radii[radii > HOLE_EDGE_SHARE * board.hole_radius_m]
    if radii.size == 0:
        return None
    nominal = board_edge_radii(board)[1:]  # the printed edges: not the drilled hole's
    scale = float(radii[-1] / nominal[-1])
    for _ in range(2):
        matched = nominal[np.argmin(np.abs(radii[:, None] / scale - nominal[None, :]), axis=1)]
        scale = float(np.median(radii / matched))
    return scale, int(radii.size)


def to_base(
    p_C: np.ndarray, n_C: np.ndarray, X_BE: np.ndarray, X_EC: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Carry a point (m) and a direction from C into B: X_BC = X_BE X_EC."""
    X_BC = np.asarray(X_BE) @ np.asarray(X_EC)
    return X_BC[:3, :3] @ p_C + X_BC[:3, 3], X_BC[:3, :3] @ n_C
