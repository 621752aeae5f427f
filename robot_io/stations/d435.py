"""The Intel RealSense D435i as the simulator renders it: what the real camera does to the
ideal images. Depth (m) comes from a stereo pair whose left imager is the depth origin D:
no depth nearer than the profile's Min-Z or beyond the maximum range, none where the right
imager cannot see what the left one does (the band beside near objects), none across depth
steps, an RMS error growing with the square of the range, and the depth stream aligned to
the colour one as `rs.align` does (holes where the two viewpoints disagree). Colour: auto-
exposure and gain, motion blur over the exposure, a rolling shutter and sensor noise.
Pixel coordinates in px, times in s, depths in m (0 = no depth).
"""

from __future__ import annotations

import math

import cv2
import numpy as np
from pegbot.models.params import CameraIntrinsics, ColorStreamSpec, DepthStreamSpec


def stereo_shadow(z: np.ndarray, fx: float, baseline_m: float, tol_px: float = 0.5) -> np.ndarray:
    """Pixels (H, W bool) of the left imager's depth `z` (m; inf or 0 = no surface) that the
    right imager, `baseline_m` along +x, cannot see: a nearer surface to their right covers
    them. A pixel u of disparity d = fx * b / z lands at u - d in the right image; it is
    hidden when some pixel u' > u lands at or left of it (u' - d' <= u - d)."""
    valid = np.isfinite(z) & (z > 0)
    d = np.where(valid, fx * baseline_m / np.where(valid, z, 1.0), 0.0)
    u = np.arange(z.shape[1], dtype=d.dtype)[None, :]
    r = np.where(valid, u - d, np.inf)
    # the smallest landing column of any pixel strictly to the right
    right_min = np.minimum.accumulate(r[:, ::-1], axis=1)[:, ::-1]
    right_min = np.concatenate([right_min[:, 1:], np.full((z.shape[0], 1), np.inf)], axis=1)
    return valid & (right_min < r - tol_px)


def depth_edges(z: np.ndarray, jump_m: float) -> np.ndarray:
    """Pixels (H, W bool) next to a depth step larger than `jump_m` (m), either side."""
    zz = np.where(np.isfinite(z) & (z > 0), z, 1e3)
    edge = np.zeros(z.shape, bool)
    dx = np.abs(np.diff(zz, axis=1)) > jump_m
    dy = np.abs(np.diff(zz, axis=0)) > jump_m
    edge[:, 1:] |= dx
    edge[:, :-1] |= dx
    edge[1:, :] |= dy
    edge[:-1, :] |= dy
    return edge


def measure_depth(z: np.ndarray, spec: DepthStreamSpec, max_m: float, unit_noise: np.ndarray) -> np.ndarray:
    """The depth stream (m, 0 = none) for the true ranges `z` (m) seen from D: noise of RMS
    spec.rms_error_m(z) (`unit_noise` is standard normal, same shape), and no depth in the
    stereo shadow, across depth steps, nearer than Min-Z or beyond `max_m`. In z's float
    precision (the simulator's depth images are float32)."""
    intr = spec.intrinsics
    finite = np.isfinite(z) & (z > 0)
    zt = np.where(finite, z, z.dtype.type(0.0))
    meas = zt + zt * zt * z.dtype.type(float(spec.rms_error_m(1.0))) * unit_noise.astype(z.dtype, copy=False)
    bad = (
        ~finite
        | stereo_shadow(z, intr.fx, spec.baseline_m)
        | depth_edges(z, spec.edge_jump_m)
        | (meas < spec.min_z)
        | (meas > max_m)
    )
    return np.where(bad, z.dtype.type(0.0), meas)


class DepthAligner:
    """The depth stream (in D, its own intrinsics) re-sampled on the colour image's pixels
    (in C, the same orientation as D), as `rs.align` does: a colour pixel takes the depth of
    the depth pixel whose point projects onto it, found by fixed-point iteration along its
    ray from the nearest, the median and the farthest range; where none does (the two viewpoints see different
    surfaces) it has no depth."""

    ITERATIONS = 2

    def __init__(self, depth: CameraIntrinsics, color: CameraIntrinsics, p_CD, tol_m: float):
        self.d, self.tol = depth, tol_m
        self.p = np.asarray(p_CD, dtype=float)
        if abs(self.p[2]) > 1e-9:
            raise ValueError(f"the depth origin must lie in the colour camera's image plane, got {self.p}")
        u, v = np.meshgrid(np.arange(color.width), np.arange(color.height))
        xn = (u - color.cx) / color.fx
        yn = (v - color.cy) / color.fy
        # a point at range z on a colour pixel's ray lands on the depth pixel A - B / z
        self.Au = (depth.fx * xn + depth.cx).astype(np.float32).ravel()
        self.Av = (depth.fy * yn + depth.cy).astype(np.float32).ravel()
        self.Bu, self.Bv = np.float32(depth.fx * self.p[0]), np.float32(depth.fy * self.p[1])
        self.shape = (color.height, color.width)
        u0 = np.clip(np.rint(self.Au).astype(np.int32), 0, depth.width - 1)
        v0 = np.clip(np.rint(self.Av).astype(np.int32), 0, depth.height - 1)
        self.zero_parallax = v0 * depth.width + u0  # the depth pixel of each colour pixel at infinity
        self._Au2, self._Av2 = self.Au.reshape(self.shape), self.Av.reshape(self.shape)

    def _sample(self, z_D: np.ndarray, z: np.ndarray) -> np.ndarray:
        """The depth image `z_D` (float32) where each colour pixel's ray at range z (the
        colour image's shape) lands: the nearest depth pixel, 0 off the image (cv2.remap)."""
        map_u = np.divide(self.Bu, z, dtype=np.float32)
        np.subtract(self._Au2, map_u, out=map_u)
        if self.Bv == 0.0:  # a baseline along x: each colour row reads one depth row
            map_v = self._Av2
        else:
            map_v = self._Av2 - self.Bv / z
        return cv2.remap(z_D, map_u, map_v, cv2.INTER_NEAREST, borderMode=cv2.BORDER_CONSTANT, borderValue=0)

    def _sample_at(self, flat: np.ndarray, at: tuple, z: np.ndarray) -> np.ndarray:
        """The same for some colour pixels only (`at` from `_pixels`), at ranges z."""
        d = self.d
        au, av, row = at
        ud = np.rint(au - self.Bu / z).astype(np.int32)
        inside = (ud >= 0) & (ud < d.width)
        if row is None:
            vd = np.rint(av - self.Bv / z).astype(np.int32)
            inside &= (vd >= 0) & (vd < d.height)
            row = vd * d.width
        else:
            inside &= row >= 0
        return np.where(inside, flat[np.where(inside, row + ud, 0)], np.float32(0.0))

    def _pixels(self, idx: np.ndarray) -> tuple:
        """What `_sample_at` needs of the colour pixels `idx` (raveled): their ray's columns
        and rows at infinity, and, with a baseline along x, the depth row each reads (its
        first pixel's index, -1 off the image)."""
        au, av = self.Au[idx], self.Av[idx]
        if self.Bv != 0.0:
            return au, av, None
        vd = np.rint(av).astype(np.int32)
        return au, av, np.where((vd >= 0) & (vd < self.d.height), vd * self.d.width, -1)

    def __call__(self, z_D: np.ndarray) -> np.ndarray:
        z_D = np.ascontiguousarray(z_D, dtype=np.float32)
        flat = z_D.ravel()
        valid = flat[flat > 0]
        out = np.zeros(self.Au.size, np.float32)
        if valid.size == 0:
            return out.reshape(self.shape)
        # the parallax moves a pixel along the baseline by at most |B| / z_min: colour
        # pixels with no depth that near (the empty sky) cannot get any
        reach = int(np.ceil(max(abs(self.Bu), abs(self.Bv)) / float(valid.min()))) + 1
        near = cv2.dilate((z_D > 0).astype(np.uint8), np.ones((2 * reach + 1, 2 * reach + 1), np.uint8))
        near = near.ravel()[self.zero_parallax].reshape(self.shape) > 0
        far = np.float32(1e3)
        # start from the nearest range first, so that a near surface wins where two map; the
        # first start samples the whole image at once, the others only what is left
        z = np.full(self.shape, valid.min(), np.float32)
        seen = np.zeros(self.shape, bool)  # met some depth from one of the starts
        for _ in range(self.ITERATIONS):
            z = self._sample(z_D, z)
            seen |= z > 0
            z[z <= 0] = far
        ok = near & (z < far) & (np.abs(self._sample(z_D, z) - z) < self.tol)
        out = np.where(ok, z, np.float32(0.0)).ravel()
        seen = seen.ravel()
        todo = np.flatnonzero(near & ~ok)
        for start in (np.median(valid), valid.max()):
            if todo.size == 0:
                break
            z = np.full(todo.shape, np.float32(start))
            at = self._pixels(todo)
            for _ in range(self.ITERATIONS):
                z = self._sample_at(flat, at, z)
                seen[todo] |= z > 0
                z = np.where(z > 0, z, far)
            check = self._sample_at(flat, at, z)
            ok = (z < far) & (np.abs(check - z) < self.tol)
            out[todo[ok]] = z[ok]
            todo = todo[~ok]
            todo = todo[seen[todo]]  # the empty sky met nothing from the first two starts: leave it
        return out.reshape(self.shape)


class AutoExposure:
    """The colour sensor's auto-exposure: a brightness factor k (the exposure over the
    renderer's nominal one, times the analogue gain) steered frame by frame toward the
    target mean grey level; exposure first, gain once the exposure is at its longest."""

    RATE = 0.5  # share of the (logarithmic) error corrected per frame

    def __init__(self, spec: ColorStreamSpec):
        self.spec = spec
        self.k: float | None = None

    def update(self, mean_grey_nominal: float) -> tuple[float, float]:
        """The (exposure s, gain) of the next frame, from its mean grey level at the nominal
        exposure. The first frame starts converged (the camera streamed before)."""
        s = self.spec
        k_max = s.exposure_max_s / s.nominal_exposure_s * s.gain_max
        k_min = s.exposure_min_s / s.nominal_exposure_s
        want = s.target_grey / max(mean_grey_nominal, 1.0)
        self.k = want if self.k is None else self.k * (want / self.k) ** self.RATE
        self.k = float(np.clip(self.k, k_min, k_max))
        exposure = min(self.k * s.nominal_exposure_s, s.exposure_max_s)
        return exposure, self.k * s.nominal_exposure_s / exposure


def image_flow_px_s(v_C: np.ndarray, w_C: np.ndarray, Z: float, intr: CameraIntrinsics) -> np.ndarray:
    """Image velocity (px/s) of the scene point on the optical axis at range Z (m) for a
    camera moving at v_C (m/s) and turning at w_C (rad/s), both in C."""
    return np.array([intr.fx * (-v_C[0] / Z - w_C[1]), intr.fy * (-v_C[1] / Z + w_C[0])])


BLUR_MIN_PX = 0.5  # a streak shorter than this (px) is not drawn
SHEAR_MIN_PX = 0.25  # nor a rolling shutter moving the last row less than this from the first (px)


def image_moves(streak_px: np.ndarray, flow_px_s: np.ndarray, readout_s: float) -> bool:
    """Whether `motion_blur` (the exposure's streak, px) or `rolling_shutter` (the flow, px/s,
    over the readout, s) changes the image at all."""
    return bool(np.hypot(*streak_px) >= BLUR_MIN_PX or np.hypot(*flow_px_s) * readout_s >= SHEAR_MIN_PX)


def motion_blur(img: np.ndarray, streak_px: np.ndarray) -> np.ndarray:
    """`img` averaged along the streak (px, x and y) that the scene draws during the exposure."""
    length = float(np.hypot(*streak_px))
    if length < BLUR_MIN_PX:
        return img
    n = int(math.ceil(length)) | 1
    kernel = np.zeros((n, n), np.float32)
    c = n // 2
    for t in np.linspace(-0.5, 0.5, 4 * n):
        kernel[int(round(c + t * streak_px[1])), int(round(c + t * streak_px[0]))] += 1.0
    return cv2.filter2D(img, -1, kernel / kernel.sum(), borderType=cv2.BORDER_REPLICATE)


def rolling_shutter(img: np.ndarray, flow_px_s: np.ndarray, readout_s: float) -> np.ndarray:
    """Rows read out one after the other over `readout_s`: each row shows the scene where the
    flow had moved it by its read time (the middle row at the frame's time)."""
    h = img.shape[0]
    shear = flow_px_s * readout_s / h  # px per row
    if np.hypot(*shear) * h < SHEAR_MIN_PX:
        return img
    M = np.array([[1.0, -shear[0], shear[0] * h / 2], [0.0, 1.0 - shear[1], shear[1] * h / 2]])
    return cv2.warpAffine(
        img,
        M,
        (img.shape[1], h),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_REPLICATE,
    )
