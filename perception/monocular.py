"""The hole's pose from one colour image, without depth: the three rings' fitted edges, of
known radii on the board, are where the board's plane must be. Each edge ellipse's points,
undistorted with the camera's lens coefficients, are carried along their rays onto a
trial plane; the plane's point (the hole's mouth) and normal are those that put every point
at its edge's radius from the mouth (a least-squares fit of 5 unknowns to some 500 points,
from both of the outer ellipse's tilts). Lengths in m, pixels in px, angles in rad.
"""

from __future__ import annotations

import cv2
import numpy as np
from scipy.optimize import least_squares

from pegbot.models.params import CameraIntrinsics
from pegbot.perception.geometry import HoleEstimate, board_edge_radii, ellipse_points
from pegbot.perception.target import Target

MIN_EDGES = 3


def _edge_rays(target: Target, intr: CameraIntrinsics, distortion) -> list[np.ndarray]:
    """Each fitted edge ellipse as POINTS_PER_EDGE rays (x, y, 1) in C, undistorted."""
    out = []
    for ellipse in target.ellipses:
        uv = np.stack(ellipse_points(ellipse), 1)
        xy = cv2.undistortPoints(uv[:, None, :], intr.K, np.asarray(distortion, float))[:, 0]
        out.append(np.column_stack([xy, np.ones(len(xy))]))
    return out


def _matched_radii(target: Target, board) -> np.ndarray:
    """Each fitted edge's radius on the board (m): the ellipses' sizes matched to the board's
    edges at the outermost one's scale (an edge the detector left out leaves a gap)."""
    sizes = np.array([0.25 * (w + h) for _, (w, h), _ in target.ellipses])
    radii = board_edge_radii(board)
    scale = sizes.max() / radii[-1]
    return radii[np.argmin(np.abs(sizes[:, None] / scale - radii[None, :]), axis=1)]


def _normal(theta_phi: np.ndarray) -> np.ndarray:
    """The unit normal (into the board, z > 0) of its tilt from the optical axis (theta)
    and the tilt's direction (phi)."""
    th, ph = theta_phi
    return np.array([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)])


def _residuals(x, rays, radii, printed=None) -> np.ndarray:
    """Each point's distance from the mouth on the plane less its edge's radius (m); with
    `printed` (a bool per point: a printed edge's, not the drilled rim's), the printed
    radii times the print's scale x[5]."""
    p, n = x[:3], _normal(x[3:5])
    d = n @ p
    on_plane = rays * (d / (rays @ n))[:, None]
    if printed is not None:
        radii = np.where(printed, radii * x[5], radii)
    return np.linalg.norm(on_plane - p, axis=1) - radii


def monocular_hole(
    target: Target,
    intr: CameraIntrinsics,
    board,
    distortion=(0.0, 0.0, 0.0, 0.0, 0.0),
    fit_print: bool = False,
) -> HoleEstimate | None:
    """The hole's mouth p_C (m) and axis n_C (into the board) in C from the target's edge
    ellipses, the board's printed radii (`board`, as `pegbot calibrate print --target`
    measured it) and the lens's `distortion` (OpenCV's k1 k2 p1 p2 k3). None with fewer than
    MIN_EDGES edges. `rms_m` is the fit's RMS radial residual on the plane (m). With
    `fit_print`, where the drilled rim is among the edges, the rings' print scale is fitted
    too, the rim's true radius fixing the range (`print_scale` of the result; else None)."""
    if len(target.ellipses) < MIN_EDGES:
        return None
    rays_per_edge = _edge_rays(target, intr, distortion)
    radius_per_edge = _matched_radii(target, board)
    rays = np.concatenate(rays_per_edge)
    radii = np.repeat(radius_per_edge, [len(r) for r in rays_per_edge])
    printed = None
    rim = np.isclose(radius_per_edge, board.hole_radius_m)
    if fit_print and rim.any() and (~rim).sum() >= 2:
        printed = np.repeat(~rim, [len(r) for r in rays_per_edge])
    # a start: the outermost ellipse's size gives the range, its axes' ratio the tilt (two
    # mirror tilts fit it: both are tried)
    k = int(np.argmax([w + h for _, (w, h), _ in target.ellipses]))
    (cx, cy), (w, h), angle = target.ellipses[k]
    major, minor = max(w, h) / 2, min(w, h) / 2
    z0 = 0.5 * (intr.fx + intr.fy) * radius_per_edge[k] / major
    centre = cv2.undistortPoints(np.array([[target.uv]], float), intr.K, np.asarray(distortion, float))[0, 0]
    p0 = np.array([centre[0], centre[1], 1.0]) * z0
    tilt = float(np.arccos(np.clip(minor / major, 0.0, 1.0)))
    minor_dir = np.radians(angle) + (np.pi / 2 if w >= h else 0.0)  # the tilt is about the major axis
    best = None
    extra = [] if printed is None else [1.0]
    for phi in (minor_dir, minor_dir + np.pi):
        x0 = np.concatenate([p0, [tilt, phi], extra])
        fit = least_squares(_residuals, x0, args=(rays, radii, printed), method="lm")
        if best is None or fit.cost < best.cost:
            best = fit
    p, n = best.x[:3], _normal(best.x[3:5])
    rms = float(np.sqrt(np.mean(best.fun**2)))
    scale = None if printed is None else float(best.x[5])
    return HoleEstimate(p, n / np.linalg.norm(n), 1.0, rms, int(len(rays)), scale)
