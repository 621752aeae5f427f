"""The target as printed: its scale and its page's curl."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class PrintSpec:
    """How the rings came out of the printer: `scale` (the print's size over the file's:
    "fit to page" prints at 0.94-0.97) and the page's curl, a tilt `curl_rad` (rad) about the
    line in the face through the hole at `curl_axis_rad` (rad from x_H), the page lifted so
        that its lowest edge touches the face. The hole is drilled: its size never scales. The
    default is the kind world's: to size and flat; `fit_to_page()` a classroom printer's."""

    scale: float = 1.0
    curl_rad: float = 0.0
    curl_axis_rad: float = 0.0
    # the ChArUco calibration board's own print (its sheet says "print at 100 %")
    charuco_scale: float = 1.0

    def __post_init__(self):
        if not 0.8 <= self.scale <= 1.2:
            raise ValueError(f"print scale {self.scale:g}: within 0.8-1.2 (a printer's fit to page)")
        if not 0.8 <= self.charuco_scale <= 1.2:
            raise ValueError(f"ChArUco print scale {self.charuco_scale:g}: within 0.8-1.2")
        if not 0.0 <= self.curl_rad <= 0.1:
            raise ValueError(f"print curl {self.curl_rad:g} rad: within 0-0.1 rad")

    @classmethod
    def flat(cls) -> PrintSpec:
        return cls(1.0, 0.0, 0.0)

    @classmethod
    def fit_to_page(cls) -> PrintSpec:
        """Printed at 97% ("fit to page"), the page curled by 0.008 rad."""
        return cls(0.97, 0.008, 0.0)

    def to_json(self) -> dict:
        return {
            "scale": self.scale,
            "curl_rad": self.curl_rad,
            "curl_axis_rad": self.curl_axis_rad,
            "charuco_scale": self.charuco_scale,
        }

    def X_HP(self, radius_m: float):
        """The page's frame P in H: turned by the curl and lifted off the face (-z_H) by
        its outer edge's rise, `radius_m` (m) the page's outer radius."""
        from pydrake.common.eigen_geometry import AngleAxis
        from pydrake.math import RigidTransform, RotationMatrix

        if self.curl_rad == 0.0:
            return RigidTransform()
        axis = np.array([np.cos(self.curl_axis_rad), np.sin(self.curl_axis_rad), 0.0])
        R = RotationMatrix(AngleAxis(self.curl_rad, axis))
        return RigidTransform(R, [0.0, 0.0, -radius_m * np.sin(self.curl_rad)])


__all__ = ["PrintSpec"]
