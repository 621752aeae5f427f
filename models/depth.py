"""The depth camera's Z16 encoding: depth as uint16 counts of a unit (the D435i's 1 mm), 0
for no return. The one conversion each way, used by the simulated camera, the image files,
the RealSense source and the recordings, so that depth read back is depth as measured."""

from __future__ import annotations

import numpy as np

Z16_MAX = 65535  # the largest count


def z16_counts(depth_m: np.ndarray, unit_m: float) -> np.ndarray:
    """Depth (m, 0 or NaN = none) as uint16 counts of `unit_m` (m), rounded, saturated."""
    x = np.multiply(depth_m, 1.0 / unit_m, dtype=np.float64)  # one scratch array, worked in place
    x[np.isnan(x)] = 0.0
    np.clip(x, 0, Z16_MAX, out=x)  # and the infinities
    np.rint(x, out=x)
    return x.astype(np.uint16)


def z16_depth_m(counts: np.ndarray, unit_m: float) -> np.ndarray:
    """Counts of `unit_m` (m) as depth (m, float64; 0 = none)."""
    return counts.astype(np.float64) * unit_m
