"""A glossy print's highlight: the room's lights mirrored in the board's face.

Drake's render engines shade diffusely, so the highlight is drawn on the rendered image:
for each light, the point m of the face where the camera sees its mirror image (a ceiling
lamp's position reflected through the face's plane, or a window's direction reflected),
and about it a Gaussian spot. Moving a distance d over a flat mirror turns the reflected
ray by about d (1/|cm| + 1/|lm|) (c the camera, l the lamp; 0 for a window), so a gloss
whose highlight is `width_rad` wide spreads over d = width_rad / (1/|cm| + 1/|lm|) on the
face, f d / |cm| px in the image. The spot is clipped to the face's outline; what stands in
front of the face (the peg) is not masked. Units: m, rad, px; grey levels of 8 bits.
"""

from __future__ import annotations

import cv2
import numpy as np

from pegbot.models.room import Room

SPOT_SIGMAS = 3.0  # the spot is drawn out to this many sigmas


def mirror_point(p_WC: np.ndarray, p_WP: np.ndarray, n_W: np.ndarray, light) -> np.ndarray | None:
    """Where on the plane through p_WP with normal n_W (towards the camera) the camera at
    p_WC sees `light` mirrored, in W (m); None when the light is behind the plane."""
    h_c = float((p_WC - p_WP) @ n_W)
    if h_c <= 0:
        return None
    if light.kind == "camera":
        return None  # a headlamp's mirror image sits on the optical axis: not modelled
    if light.kind == "window":
        d = np.asarray(light.direction, float)
        d = d / np.linalg.norm(d)
        if d @ n_W >= 0:
            return None
        r = d - 2 * (d @ n_W) * n_W  # the reflected ray leaves the face along r: m = c - t r
        t = h_c / float(r @ n_W)
        return p_WC - t * r
    p_L = np.asarray(light.position_m, float)
    h_l = float((p_L - p_WP) @ n_W)
    if h_l <= 0:
        return None
    mirrored = p_L - 2 * h_l * n_W
    return p_WC + (mirrored - p_WC) * (h_c / (h_c + h_l))


def add_highlights(
    rgb: np.ndarray,
    X_WC: np.ndarray,
    K: np.ndarray,
    X_WH: np.ndarray,
    half_size_m: tuple[float, float],
    room: Room,
    brightness: float = 1.0,
) -> None:
    """Add the room's highlights on the face (the plane z_H = 0 of X_WH, within
    +-half_size_m along x_H, y_H) to the 8-bit RGB image `rgb` in place; X_WC the camera
    (4x4, z forward), K its intrinsics (3x3, px)."""
    if room.gloss <= 0:
        return
    X_CW, X_HW = np.linalg.inv(X_WC), np.linalg.inv(X_WH)
    p_WC = X_WC[:3, 3]
    n_W = -X_WH[:3, 2]  # the face looks against z_H
    p_WH = X_WH[:3, 3]
    hx, hy = half_size_m
    corners_H = np.array([[-hx, -hy, 0, 1], [hx, -hy, 0, 1], [hx, hy, 0, 1], [-hx, hy, 0, 1]]).T
    corners_C = (X_CW @ X_WH @ corners_H)[:3]
    if (corners_C[2] <= 1e-3).any():
        return
    uv = (K @ corners_C)[:2] / corners_C[2]
    H, W = rgb.shape[:2]
    for light in room.lights:
        m = mirror_point(p_WC, p_WH, n_W, light)
        if m is None:
            continue
        m_H = X_HW @ np.append(m, 1.0)
        if abs(m_H[0]) > hx + 0.05 or abs(m_H[1]) > hy + 0.05:
            continue  # the spot's centre well off the face: nothing of it on the face
        cm = float(np.linalg.norm(m - p_WC))
        lm = np.inf if light.kind == "window" else float(np.linalg.norm(np.asarray(light.position_m) - m))
        spread_m = room.gloss_width_rad / (1.0 / cm + 1.0 / lm)
        p_C = (X_CW @ np.append(m, 1.0))[:3]
        if p_C[2] <= 1e-3:
            continue
        u, v = (K @ p_C)[:2] / p_C[2]
        sigma = float(K[0, 0]) * spread_m / p_C[2]
        r = int(np.ceil(SPOT_SIGMAS * sigma))
        u0, u1 = max(0, int(u) - r), min(W, int(u) + r + 1)
        v0, v1 = max(0, int(v) - r), min(H, int(v) + r + 1)
        if u0 >= u1 or v0 >= v1:
            continue
        mask = np.zeros((v1 - v0, u1 - u0), np.uint8)
        cv2.fillConvexPoly(mask, np.round((uv.T - [u0, v0]) * 16).astype(np.int32), 1, cv2.LINE_8, 4)
        if not mask.any():
            continue
        du = np.arange(u0, u1) - u
        dv = np.arange(v0, v1) - v
        spot = np.exp(-0.5 * (dv[:, None] ** 2 + du[None, :] ** 2) / sigma**2) * mask
        peak = 255.0 * room.gloss * light.intensity * brightness
        patch = rgb[v0:v1, u0:u1].astype(np.float32)
        patch += spot[..., None] * (peak * np.asarray(light.rgb(), np.float32))
        rgb[v0:v1, u0:u1] = np.clip(patch, 0, 255).astype(np.uint8)


__all__ = ["add_highlights", "mirror_point"]
