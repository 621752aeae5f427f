"""A lens's distortion taken out of its frames: a camera whose lens bends the image (a wide
UVC lens; robot.toml's `[camera] distortion`, OpenCV's k1 k2 p1 p2 k3) gives the station's
frames rectified, as the D435i's colour stream comes, so that everything downstream (the
target, the peg, the hole from one image) sees a pinhole camera of the robot's
intrinsics. Pixels in px."""

from __future__ import annotations

import cv2
import numpy as np


class Rectifier:
    """Each frame remapped to the pinhole view of `intrinsics` (the map built once; bilinear);
    with no distortion, the frame as it is."""

    def __init__(self, intrinsics, distortion):
        d = np.asarray(distortion, dtype=float)
        self.identity = not np.any(d)
        self._maps = None
        if not self.identity:
            K = intrinsics.K
            self._maps = cv2.initUndistortRectifyMap(K, d, None, K, intrinsics.size, cv2.CV_16SC2)

    def __call__(self, image: np.ndarray) -> np.ndarray:
        """The rectified `image` (H, W, C), a new array (the same one without distortion)."""
        if self.identity:
            return image
        return cv2.remap(image, *self._maps, cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT)


__all__ = ["Rectifier"]
