"""The D435i's depth stream compiled (numba): `d435.measure_depth` and `d435.DepthAligner`
fused into one pass over the rendered ranges, the same arithmetic in the same precision
(float32 for the measurement, float64 for the footprints), so the same image bit for bit.
Ranges in m (0 = no depth), pixel coordinates in px.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from pegbot.models.params import CameraIntrinsics, DepthStreamSpec

from .d435 import DepthAligner


@njit(cache=True, nogil=True)
def _measure(z, noise, rms_coef, fx_b, tol_px, jump_m, min_z, max_m, meas):
    """measure_depth's stream into `meas` (H, W float32): every threshold float32, as numpy
    casts a Python float against a float32 array."""
    H, W = z.shape
    bad = np.zeros((H, W), np.bool_)
    far = np.float32(1e3)  # depth_edges' stand-in for no surface
    for i in range(H):
        m = np.float32(np.inf)  # the smallest landing column right of j
        for j in range(W - 1, -1, -1):
            zij = z[i, j]
            valid = math.isfinite(zij) and zij > 0
            zt = zij if valid else np.float32(0.0)
            meas[i, j] = zt * zt * rms_coef * noise[i, j] + zt
            if not valid:
                bad[i, j] = True
                r = np.float32(np.inf)
            else:
                r = np.float32(j) - fx_b / zij
                if m < r - tol_px:  # the stereo shadow: a nearer surface to the right covers it
                    bad[i, j] = True
            if r < m:
                m = r
        for j in range(W - 1):  # depth steps, either side
            a = z[i, j] if (math.isfinite(z[i, j]) and z[i, j] > 0) else far
            b = z[i, j + 1] if (math.isfinite(z[i, j + 1]) and z[i, j + 1] > 0) else far
            if abs(b - a) > jump_m:
                bad[i, j] = True
                bad[i, j + 1] = True
    for i in range(H - 1):
        for j in range(W):
            a = z[i, j] if (math.isfinite(z[i, j]) and z[i, j] > 0) else far
            b = z[i + 1, j] if (math.isfinite(z[i + 1, j]) and z[i + 1, j] > 0) else far
            if abs(b - a) > jump_m:
                bad[i, j] = True
                bad[i + 1, j] = True
    for i in range(H):
        for j in range(W):
            v = meas[i, j]
            if bad[i, j] or v < min_z or v > max_m:
                meas[i, j] = 0.0


@njit(cache=True, nogil=True)
def _align(z_D, a, b, B, row_first, row_n, out):
    """DepthAligner's footprints: each depth pixel's on the colour image `out` (Hc, Wc),
    the nearest surface where they overlap, 0 where none lands. `row_first`/`row_n`: the
    footprints' rows of each depth row when there is no vertical parallax (else empty)."""
    Hc, Wc = out.shape
    out[:, :] = np.inf
    h_a_u, h_a_v = 0.5 / a[0], 0.5 / a[1]
    for i in range(z_D.shape[0]):
        for j in range(z_D.shape[1]):
            zf = z_D[i, j]
            if not zf > 0:
                continue
            inv = 1.0 / np.float64(zf)
            c = (j + B[0] * inv - b[0]) / a[0]
            u_lo = math.ceil(c - h_a_u)
            nu = math.ceil(c + h_a_u) - u_lo
            if row_first.size:
                v_lo, nv = row_first[i], row_n[i]
            else:
                c = (i + B[1] * inv - b[1]) / a[1]
                v_lo = math.ceil(c - h_a_v)
                nv = math.ceil(c + h_a_v) - v_lo
            for kv in range(nv):
                r = v_lo + kv
                if r < 0 or r >= Hc:
                    continue
                for ku in range(nu):
                    col = u_lo + ku
                    if 0 <= col < Wc and zf < out[r, col]:
                        out[r, col] = zf
    for r in range(Hc):
        for col in range(Wc):
            if math.isinf(out[r, col]):
                out[r, col] = 0.0


class DepthStream:
    """The depth stream on the colour image's pixels: `measure_depth` then `DepthAligner`,
    compiled and fused (the same values bit for bit)."""

    def __init__(self, spec: DepthStreamSpec, color: CameraIntrinsics, max_m: float):
        intr = spec.intrinsics
        f32 = np.float32
        ref = DepthAligner(intr, color, spec.p_CD)
        self.shape = ref.shape
        self._a, self._b, self._B = ref._a, ref._b, ref._B
        rows = ref._row_footprints
        self._rows = (np.zeros(0, np.int64), np.zeros(0, np.int64)) if rows is None else rows
        # the thresholds as numpy applies a Python float to a float32 array: cast to float32
        self._measure_args = (
            f32(spec.subpixel / (intr.fx * spec.baseline_m)),
            f32(intr.fx * spec.baseline_m),
            f32(0.5),
            f32(spec.edge_jump_m),
            f32(spec.min_z),
            f32(max_m),
        )
        self._meas = np.empty((intr.height, intr.width), np.float32)

    def __call__(self, z: np.ndarray, unit_noise: np.ndarray, out: np.ndarray) -> np.ndarray:
        """The aligned depth (m, 0 = none) of the true ranges `z` (m, float32, the depth
        imager's shape; inf or 0 = no surface) with standard normal `unit_noise` (float32, the
        same shape), into `out` (float32, the colour image's shape)."""
        _measure(z, unit_noise, *self._measure_args, self._meas)
        _align(self._meas, self._a, self._b, self._B, *self._rows, out)
        return out
