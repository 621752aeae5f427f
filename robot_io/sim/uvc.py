"""A UVC colour camera as the simulator renders it (LeKiwi's wrist camera): what a cheap
USB camera does to the ideal image. Its wide lens bends straight lines (OpenCV's radial and
tangential model, coefficients k1 k2 p1 p2 k3); its sensor exposes by auto-exposure and
white balance, blurs over the exposure, reads its rows out one after the other (a
rolling shutter) and adds noise growing with the gain; and the image crosses USB as MJPEG,
with JPEG's blocks and ringing. Pixel coordinates in px, times in s. No depth.
"""

from __future__ import annotations

import cv2
import numpy as np
from pydrake.common.value import Value
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from pegbot.models.drake_compat import weak_calc
from pegbot.models.params import CameraIntrinsics
from pegbot.robot_io.sim import ports
from pegbot.robot_io.sim.d435 import ColorSensor

MJPEG_QUALITY = 80  # the UVC bridge's JPEG quality (most run 70-90)


def render_margin_px(intr: CameraIntrinsics, distortion) -> int:
    """How far (px) beyond each side of the image the pinhole view must be rendered for
    every distorted pixel to find its source: the farthest the lens takes a pixel out."""
    h, w = intr.height, intr.width
    corners = np.array([[0, 0], [w - 1, 0], [0, h - 1], [w - 1, h - 1], [w // 2, 0], [0, h // 2]], float)
    src = cv2.undistortPoints(corners[:, None, :], intr.K, np.asarray(distortion, float), P=intr.K)[:, 0]
    out = np.maximum(np.maximum(-src[:, 0], src[:, 0] - (w - 1)), np.maximum(-src[:, 1], src[:, 1] - (h - 1)))
    return int(np.ceil(max(0.0, float(out.max())))) + 2


def widened(intr: CameraIntrinsics, margin_px: int) -> CameraIntrinsics:
    """The pinhole intrinsics of the same lens on a canvas `margin_px` larger on each side."""
    m = int(margin_px)
    return CameraIntrinsics(
        intr.width + 2 * m, intr.height + 2 * m, intr.fx, intr.fy, intr.cx + m, intr.cy + m
    )


class LensDistortion:
    """The lens: each pixel of the distorted image takes the pinhole canvas's light from
    where the undistorted ray of that pixel lands (a remap built once)."""

    def __init__(self, intr: CameraIntrinsics, distortion, margin_px: int):
        h, w = intr.height, intr.width
        u, v = np.meshgrid(np.arange(w, dtype=np.float64), np.arange(h, dtype=np.float64))
        pts = np.stack([u.ravel(), v.ravel()], 1)[:, None, :]
        src = cv2.undistortPoints(pts, intr.K, np.asarray(distortion, float), P=intr.K)[:, 0]
        self.map_x = (src[:, 0] + margin_px).reshape(h, w).astype(np.float32)
        self.map_y = (src[:, 1] + margin_px).reshape(h, w).astype(np.float32)

    def __call__(self, canvas: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """The distorted image (the intrinsics' size) of the pinhole `canvas`."""
        return cv2.remap(
            canvas, self.map_x, self.map_y, cv2.INTER_LINEAR, dst=out, borderMode=cv2.BORDER_REPLICATE
        )


def mjpeg(img: np.ndarray, quality: int = MJPEG_QUALITY) -> np.ndarray:
    """`img` (8-bit, 3 channels) through a JPEG encoder and decoder at `quality` (0-100)."""
    ok, data = cv2.imencode(".jpg", img, [cv2.IMWRITE_JPEG_QUALITY, int(quality)])
    if not ok:
        raise RuntimeError("JPEG encoding failed")
    return cv2.imdecode(data, cv2.IMREAD_COLOR)


class UvcEffects(LeafSystem):
    """What the UVC camera makes of the rendered pinhole canvas: the lens's distortion,
    then its sensor (`d435.ColorSensor`: auto-exposure, white balance, motion blur, the
    rolling shutter, noise growing with the gain), then MJPEG; with `ideal`, the pinhole
    view (no distortion) and plain noise."""

    def __init__(
        self,
        camera,
        canvas: CameraIntrinsics,
        distortion,
        margin_px: int,
        pixel_noise: float,
        seed: int,
        white_balance: bool,
        ideal: bool = False,
    ):
        super().__init__()
        self.ideal = ideal
        intr = camera.intrinsics
        w, h = intr.width, intr.height
        self.lens = LensDistortion(intr, distortion, margin_px)
        self.sensor = ColorSensor(camera, pixel_noise, np.random.default_rng(seed), white_balance)
        self._bent = np.empty((h, w, 3), np.uint8)
        self._color = self.DeclareAbstractInputPort(
            "color_in", Value(ImageRgba8U(canvas.width, canvas.height))
        )
        self._vel = self.DeclareVectorInputPort("velocity", 6)
        self.DeclareAbstractOutputPort(
            ports.COLOR_IMAGE, lambda: Value(ImageRgba8U(w, h)), weak_calc(self._out_color)
        )

    def release(self) -> None:
        """Free the noise bank and the work images (see SimDiagram.release)."""
        self.sensor.release()
        self._bent = self.lens = None

    def _out_color(self, context, output):
        canvas = cv2.cvtColor(self._color.Eval(context).data, cv2.COLOR_RGBA2RGB)
        rgb = self.lens(canvas, out=self._bent)
        t = context.get_time()
        if self.ideal:  # the ideal camera (unit tests): the pinhole view and plain noise
            frame = cv2.add(rgb, self.sensor.noise_bank[self.sensor.frame_index(t)], dtype=cv2.CV_8U)
        else:
            frame = mjpeg(self.sensor(rgb, t, self._vel.Eval(context)))
        cv2.cvtColor(frame, cv2.COLOR_RGB2RGBA, dst=output.get_mutable_value().mutable_data)
