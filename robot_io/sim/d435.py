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
    r = np.where(valid, z, np.inf)
    np.divide(fx * baseline_m, r, out=r)  # the disparity d, 0 where no surface
    np.subtract(np.arange(z.shape[1], dtype=r.dtype)[None, :], r, out=r)  # u - d
    r[~valid] = np.inf
    # from the right: the smallest landing column of pixels W-1-j .. W-1 at j
    from_right = np.minimum.accumulate(r[:, ::-1], axis=1)
    hidden = np.zeros(z.shape, bool)  # the last column has nothing to its right
    np.less(from_right[:, -2::-1], r[:, :-1] - tol_px, out=hidden[:, :-1])
    return hidden & valid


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
    meas = spec.rms_error_m(zt)
    meas *= unit_noise.astype(z.dtype, copy=False)
    meas += zt
    bad = ~finite
    bad |= stereo_shadow(z, intr.fx, spec.baseline_m)
    bad |= depth_edges(z, spec.edge_jump_m)
    bad |= meas < spec.min_z
    bad |= meas > max_m
    meas[bad] = 0.0
    return meas


class DepthAligner:
    """The depth stream (in D, its own intrinsics) re-sampled on the colour image's pixels
    (in C, the same orientation as D), as `rs.align` does: each depth pixel's footprint on
    the colour image (the colour pixels whose ray, at that pixel's range, lands on it) takes
    its depth; where footprints overlap the nearest surface wins, and colour pixels no
    footprint covers (the two viewpoints see different surfaces, or the range changes
    between neighbours) have no depth."""

    def __init__(self, depth: CameraIntrinsics, color: CameraIntrinsics, p_CD):
        self.shape = (color.height, color.width)
        p = np.asarray(p_CD, dtype=float)
        if abs(p[2]) > 1e-9:
            raise ValueError(f"the depth origin must lie in the colour camera's image plane, got {p}")
        # a point at range z on colour pixel (u, v)'s ray lands on depth pixel
        # (a_u u + b_u - B_u / z, a_v v + b_v - B_v / z)
        self._a = np.array([depth.fx / color.fx, depth.fy / color.fy])
        self._b = np.array(
            [depth.cx - depth.fx * color.cx / color.fx, depth.cy - depth.fy * color.cy / color.fy]
        )
        self._B = np.array([depth.fx * p[0], depth.fy * p[1]])
        # with no vertical parallax a depth row's footprint rows are the same at every range
        self._row_footprints = self._footprints(1, np.arange(depth.height), 0.0) if self._B[1] == 0 else None

    def _footprints(self, k: int, idx: np.ndarray, inv) -> tuple[np.ndarray, np.ndarray]:
        """Along axis k (0: columns, 1: rows), the footprints [first, first + n) on the colour
        image (px) of depth pixels at index `idx` (px) and inverse range `inv` (1/m)."""
        centre = (idx + self._B[k] * inv - self._b[k]) / self._a[k]
        first = np.ceil(centre - 0.5 / self._a[k]).astype(np.intp)
        return first, np.ceil(centre + 0.5 / self._a[k]).astype(np.intp) - first

    def __call__(self, z_D: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The aligned depth (colour image's shape, m, 0 = none) of depth image z_D (m, 0 =
        none), written into `out` (a C-contiguous float32 array of that shape) when given."""
        z_D = np.asarray(z_D, dtype=np.float32)
        H, W = self.shape
        if out is None:
            out = np.empty(self.shape, np.float32)
        elif out.shape != self.shape or out.dtype != np.float32 or not out.flags.c_contiguous:
            raise ValueError(
                f"out must be a C-contiguous float32 array of shape {self.shape}, got {out.shape}"
            )
        has_depth = z_D > 0
        found = cv2.findNonZero(has_depth.view(np.uint8))  # row by row, as np.nonzero
        if found is None:
            out.fill(0.0)
            return out
        cols, rows = found.reshape(-1, 2).T
        z = z_D[has_depth]
        inv = 1.0 / z.astype(np.float64)
        # each depth pixel's footprint: colour columns [u_lo, u_lo + nu), rows [v_lo, v_lo + nv)
        u_lo, nu = self._footprints(0, cols, inv)
        if self._row_footprints is None:
            v_lo, nv = self._footprints(1, rows, inv)
        else:
            v_lo, nv = (table[rows] for table in self._row_footprints)
        nearest = out.reshape(H * W)  # a view: out is C-contiguous
        nearest.fill(np.inf)
        # the footprint's columns and rows that are on it and in the image, one offset at a time
        cols_in = [(nu > k) & (u_lo + k >= 0) & (u_lo + k < W) for k in range(int(nu.max(initial=0)))]
        rows_in = [(nv > k) & (v_lo + k >= 0) & (v_lo + k < H) for k in range(int(nv.max(initial=0)))]
        corner = v_lo * W + u_lo  # each footprint's first colour pixel, raveled
        for kv, row_in in enumerate(rows_in):
            for ku, col_in in enumerate(cols_in):
                sel = row_in & col_in
                np.minimum.at(nearest, corner[sel] + (kv * W + ku), z[sel])
        nearest[np.isinf(nearest)] = 0.0
        return out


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


class AutoWhiteBalance:
    """The colour sensor's auto white balance: per-channel gains steered frame by frame
    toward a grey world (each channel's mean equal to their mean), as the camera's own AWB
    does under a warm bulb or daylight; within [GAIN_MIN, GAIN_MAX] (a scene of one colour
    is not made grey)."""

    RATE = 0.5  # share of the (logarithmic) error corrected per frame
    GAIN_MIN, GAIN_MAX = 0.6, 1.8

    def __init__(self):
        self.gains: np.ndarray | None = None

    def update(self, channel_means) -> np.ndarray:
        """The gains (R, G, B) of the next frame from this frame's channel means (grey
        levels, at gains 1). The first frame starts converged."""
        m = np.maximum(np.asarray(channel_means[:3], float), 1.0)
        want = np.clip(m.mean() / m, self.GAIN_MIN, self.GAIN_MAX)
        self.gains = want if self.gains is None else self.gains * (want / self.gains) ** self.RATE
        return self.gains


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


def motion_blur(img: np.ndarray, streak_px: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
    """`img` averaged along the streak (px, x and y) that the scene draws during the exposure
    (into `out`, of img's shape and type and not img, when given; img itself when the streak
    changes nothing)."""
    length = float(np.hypot(*streak_px))
    if length < BLUR_MIN_PX:
        return img
    n = int(math.ceil(length)) | 1
    if n == 1:  # the streak's samples all fall on the centre pixel: an identity kernel
        return img
    kernel = np.zeros((n, n), np.float32)
    c = n // 2
    for t in np.linspace(-0.5, 0.5, 4 * n):
        kernel[int(round(c + t * streak_px[1])), int(round(c + t * streak_px[0]))] += 1.0
    return cv2.filter2D(img, -1, kernel / kernel.sum(), dst=out, borderType=cv2.BORDER_REPLICATE)


def rolling_shutter(
    img: np.ndarray, flow_px_s: np.ndarray, readout_s: float, out: np.ndarray | None = None
) -> np.ndarray:
    """Rows read out one after the other over `readout_s`: each row shows the scene where the
    flow had moved it by its read time (the middle row at the frame's time); into `out` as
    for `motion_blur`."""
    h = img.shape[0]
    shear = flow_px_s * readout_s / h  # px per row
    if np.hypot(*shear) * h < SHEAR_MIN_PX:
        return img
    M = np.array([[1.0, -shear[0], shear[0] * h / 2], [0.0, 1.0 - shear[1], shear[1] * h / 2]])
    return cv2.warpAffine(
        img,
        M,
        (img.shape[1], h),
        dst=out,
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_REPLICATE,
    )


class ColorSensor:
    """A rolling-shutter colour sensor's own effects on each frame (the D435i's, a UVC
    camera's): auto-exposure (and, with `white_balance`, auto white balance), motion blur
    over the exposure, the rolling shutter, then noise growing with the gain, rounded and
    saturated to 8 bits. The noise comes from a bank of BANK seeded frames (drawn from
    `rng`), picked by the frame's time: deterministic and cheap."""

    BANK = 8
    FLOW_RANGE_M = 0.3  # range (m) at which the motion's image speed is taken when no depth

    def __init__(self, camera, pixel_noise: float, rng: np.random.Generator, white_balance: bool = False):
        self.cam = camera
        h, w = camera.intrinsics.height, camera.intrinsics.width
        grey = rng.standard_normal((self.BANK, h, w, 1), dtype=np.float32)
        # the same noise on the three channels (a grey sensor noise), laid out for OpenCV
        self.noise_bank = np.repeat(grey * np.float32(pixel_noise), 3, axis=3)
        self.exposure = AutoExposure(camera.color)
        self.white_balance = AutoWhiteBalance() if white_balance else None
        self._wb = np.ones(3, np.float32)
        self._last_t = None
        # the work images, reused frame after frame (fresh ones cost their pages every
        # frame): balanced, then exposed, blurred and sheared, then noisy
        self._noisy, self._balanced = np.empty((h, w, 3), np.uint8), np.empty((h, w, 3), np.uint8)
        self._linear = [np.empty((h, w, 3), np.float32) for _ in range(3)]

    def frame_index(self, t: float) -> int:
        """The noise bank's frame for the frame at time t (s)."""
        return int(round(t * self.cam.frame_rate_hz)) % self.BANK

    def release(self) -> None:
        """Free the noise bank and the work images."""
        self.noise_bank = self._noisy = self._balanced = self._linear = None

    def __call__(self, rgb: np.ndarray, t: float, velocity: np.ndarray) -> np.ndarray:
        """The frame at time t (s) the sensor makes of the light `rgb` (RGB uint8 at the
        nominal exposure) while the camera moves at `velocity` ([w_C, v_C] rad/s, m/s)."""
        if self._last_t != t:  # one exposure and white balance decision per frame
            self._last_t = t
            means = cv2.mean(rgb)[:3]
            self._exposure_s, self._gain = self.exposure.update(float(np.mean(means)))
            if self.white_balance is not None:
                self._wb = self.white_balance.update(means).astype(np.float32)
        color = self.cam.color
        k = self._exposure_s / color.nominal_exposure_s * self._gain
        if self.white_balance is not None:  # its gains on each channel before the exposure's
            rgb = cv2.multiply(rgb, (*self._wb.tolist(), 0.0), dst=self._balanced, dtype=cv2.CV_8U)
        flow = image_flow_px_s(velocity[3:], velocity[:3], self.FLOW_RANGE_M, self.cam.intrinsics)
        img = rgb  # still: exposed in the one pass below, in 8 bits
        if image_moves(flow * self._exposure_s, flow, color.readout_s):
            exposed, blurred, sheared = self._linear
            np.multiply(rgb, np.float32(k), out=exposed)
            img = motion_blur(exposed, flow * self._exposure_s, out=blurred)
            img = rolling_shutter(img, flow, color.readout_s, out=sheared)
            k = 1.0
        # exposed, noisy, rounded and saturated to 8 bits in one pass
        return cv2.addWeighted(
            img,
            k,
            self.noise_bank[self.frame_index(t)],
            np.sqrt(self._gain),
            0.0,
            dst=self._noisy,
            dtype=cv2.CV_8U,
        )
