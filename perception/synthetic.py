"""Synthetic views of the target board with known truth, for tests and benchmarks.

A pinhole camera (intrinsics in px) looks at a board whose hole frame H sits at X_CH
(camera frame C: x right, y down, z forward; H: z_H into the board). Each pixel is
supersampled, then lighting gradients, distractor circles, blur and noise are applied.
Colour is 8-bit BGR; depth is in m (0 where there is no return: inside the hole, off
the board when `background_depth_m` is 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import cv2
import numpy as np

from pegbot.models import CameraIntrinsics
from pegbot.models.board import BoardSpec

WHITE = 0.92
DARK = 0.08
HOLE = 0.03


@dataclass
class ViewOptions:
    """How to spoil a view: lighting gain across the image (0 = flat), blur sigma (px),
    sensor noise sigma (grey levels), depth noise sigma (m), distractors, supersampling."""

    lighting_gradient: float = 0.0
    lighting_angle_rad: float = 0.0
    blur_sigma_px: float = 0.0
    noise_grey: float = 0.0
    depth_noise_m: float = 0.0
    distractors: list[dict] = field(default_factory=list)
    background: float = 0.45
    background_depth_m: float = 0.0
    supersample: int = 3
    seed: int = 0
    target: bool = True  # False: the board bare but for the distractors
    print_scale: float = 1.0  # the rings printed at this scale (the hole is drilled: unscaled)


@dataclass
class View:
    """A rendered view and its truth: hole centre (px), hole position and axis in C (m)."""

    color: np.ndarray
    depth_m: np.ndarray
    uv_true: np.ndarray
    p_C_true: np.ndarray
    n_C_true: np.ndarray


def look_at_board(
    distance_m: float, tilt_rad: float = 0.0, roll_rad: float = 0.0, offset_m=(0.0, 0.0)
) -> np.ndarray:
    """X_CH (4x4) of a board `distance_m` ahead, turned by `tilt_rad` about its vertical
    axis, rotated in-plane by `roll_rad`, its hole shifted by `offset_m` (x, y in C)."""
    c, s = np.cos(tilt_rad), np.sin(tilt_rad)
    R_tilt = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    cr, sr = np.cos(roll_rad), np.sin(roll_rad)
    R_roll = np.array([[cr, -sr, 0], [sr, cr, 0], [0, 0, 1]])
    X = np.eye(4)
    X[:3, :3] = R_tilt @ R_roll
    X[:3, 3] = [offset_m[0], offset_m[1], distance_m]
    return X


DISTRACTOR_KINDS = ("disc", "ring", "rings2", "washer", "text")


def _distractor(albedo: np.ndarray, on_board: np.ndarray, xh, yh, d: dict) -> None:
    """Paint one distractor on the board's plane (in place): {"x", "y", "r"} (m) and
    "kind": "disc", "ring" ("width", m; the default kind when a width is given), "rings2"
    (two concentric rings in the target's outer two's proportions, r the outer's outer
    edge), "washer" (a grey annulus, its hole 0.45 r), "text" (lines of dark words in a
    square of half-side r, "seed" their layout). Only the samples within its reach of its
    centre are computed (the same image as computing every one, a fraction of the time)."""
    kind = d.get("kind", "ring" if d.get("width", 0.0) > 0 else "disc")
    r = d["r"]
    reach = r + d.get("width", 0.25 * r) / 2 if kind == "ring" else r
    near = on_board & (np.abs(xh - d["x"]) <= reach) & (np.abs(yh - d["y"]) <= reach)
    at = np.flatnonzero(near)
    x, y = xh.ravel()[at] - d["x"], yh.ravel()[at] - d["y"]
    rr = np.hypot(x, y)
    if kind == "disc":
        mask = rr <= r
    elif kind == "ring":
        mask = np.abs(rr - r) <= d.get("width", 0.25 * r) / 2
    elif kind == "rings2":
        k = r / 0.0245
        mask = (np.abs(rr - 0.023 * k) <= 0.0015 * k) | (np.abs(rr - 0.017 * k) <= 0.0015 * k)
    elif kind == "washer":
        albedo.ravel()[at[(rr <= r) & (rr >= 0.45 * r)]] = 0.5
        return
    elif kind == "text":
        rng = np.random.default_rng(d.get("seed", 0))
        line = r / 6
        row = np.floor((y + r) / line)
        in_square = (np.abs(x) <= r) & (np.abs(y) <= r)
        ink = np.abs(((y + r) % line) - line / 2) <= 0.22 * line  # the lines' letters' height
        # words: each line's breaks at its own places
        breaks = rng.uniform(0.0, 1.0, (12, 40)).cumsum(axis=1) * (r / 8)
        mask = np.zeros(x.shape, bool)
        for k in range(12):
            on_row = in_square & ink & (row == k)
            if not on_row.any():
                continue
            idx = np.searchsorted(breaks[k], x[on_row] + r)
            word = (idx % 2 == 0) & (((x[on_row] + r) * 2000).astype(int) % 3 != 0)  # letters' gaps
            mask[on_row] = word
    else:
        raise ValueError(f"distractor kind {kind!r}: one of {', '.join(DISTRACTOR_KINDS)}")
    albedo.ravel()[at[mask]] = DARK


def clutter_options(rng: np.random.Generator, board: BoardSpec, target: bool, n: int) -> list[dict]:
    """`n` distractors of every kind (DISTRACTOR_KINDS) at free places on a board, clear of
    the target's print when `target`, none overlapping another (m)."""
    half = min(board.width_m, board.height_m) / 2
    taken = [(0.0, 0.0, board.ring_centre_radii_m[-1] + board.ring_width_m / 2 + 0.004)] if target else []
    out: list[dict] = []
    for _ in range(200):
        if len(out) == n:
            break
        kind = str(rng.choice(DISTRACTOR_KINDS))
        r = float(rng.uniform(0.006, 0.026 if not target else 0.018))
        x, y = (float(v) for v in rng.uniform(-1, 1, 2) * (half - r))
        if all(np.hypot(x - a, y - b) >= r + c + 0.002 for a, b, c in taken):
            taken.append((x, y, r))
            out.append(
                {"kind": kind, "x": x, "y": y, "r": r, "width": 0.003, "seed": int(rng.integers(1 << 16))}
            )
    return out


def render_view(
    intr: CameraIntrinsics, board: BoardSpec, X_CH: np.ndarray, options: ViewOptions | None = None
) -> View:
    """Render the board (and distractors) seen from the camera."""
    o = options or ViewOptions()
    rng = np.random.default_rng(o.seed)
    W, H, k = intr.width, intr.height, max(1, o.supersample)
    offs = (np.arange(k) + 0.5) / k - 0.5
    us = (np.arange(W)[None, :, None] + offs[None, None, :]).repeat(H, 0)  # (H, W, k)
    vs = (np.arange(H)[:, None, None] + offs[None, None, :]).repeat(W, 1)
    us = np.repeat(us[..., :, None], k, axis=-1).reshape(H, W, k * k)
    vs = np.repeat(vs[..., None, :], k, axis=-2).reshape(H, W, k * k)
    dx = (us - intr.cx) / intr.fx
    dy = (vs - intr.cy) / intr.fy
    R, p = X_CH[:3, :3], X_CH[:3, 3]
    n = R[:, 2]
    denom = n[0] * dx + n[1] * dy + n[2]
    lam = np.where(np.abs(denom) > 1e-9, (n @ p) / denom, -1.0)
    Px, Py, Pz = lam * dx - p[0], lam * dy - p[1], lam - p[2]
    xh = R[0, 0] * Px + R[1, 0] * Py + R[2, 0] * Pz
    yh = R[0, 1] * Px + R[1, 1] * Py + R[2, 1] * Pz
    rho = np.hypot(xh, yh)
    on_board = (lam > 0) & (np.abs(xh) <= board.width_m / 2) & (np.abs(yh) <= board.height_m / 2)
    albedo = np.full(rho.shape, o.background)
    albedo[on_board] = WHITE
    half = o.print_scale * board.ring_width_m / 2
    in_hole = on_board & (rho <= board.hole_radius_m) & o.target
    if o.target:
        for rc in board.ring_centre_radii_m:
            albedo[on_board & (np.abs(rho - o.print_scale * rc) <= half)] = DARK
        albedo[in_hole] = HOLE
    for d in o.distractors:
        _distractor(albedo, on_board, xh, yh, d)
    img = albedo.mean(axis=-1)
    uu, vv = np.meshgrid(np.arange(W) / W - 0.5, np.arange(H) / H - 0.5)
    gain = 1.0 + o.lighting_gradient * (np.cos(o.lighting_angle_rad) * uu + np.sin(o.lighting_angle_rad) * vv)
    img = img * gain * 255.0
    if o.blur_sigma_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), o.blur_sigma_px)
    if o.noise_grey > 0:
        img = img + rng.normal(0.0, o.noise_grey, img.shape)
    gray = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    color = cv2.cvtColor(gray, cv2.COLOR_GRAY2BGR)
    centre = k * k // 2
    depth = np.where(on_board[..., centre], lam[..., centre], o.background_depth_m)
    depth = np.where(in_hole[..., centre], 0.0, depth)
    if o.depth_noise_m > 0:
        depth = np.where(depth > 0, depth + rng.normal(0.0, o.depth_noise_m, depth.shape), 0.0)
    uv = intr.project(p)
    return View(color, depth, uv, p.copy(), n.copy())
