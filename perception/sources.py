"""Camera sources behind one interface: image files, a folder of image pairs, the
RealSense (optional `pyrealsense2`), and (in `robot_io`) the simulated camera.

A frame is a BGR colour image (8-bit) and, when there is one, a depth image in m
(0 = no return). Depth files are 16-bit PNGs in millimetres (the RealSense convention).
"""

from __future__ import annotations

import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import cv2
import numpy as np

from pegbot.models.depth import z16_counts, z16_depth_m
from pegbot.perception.exceptions import CameraError, CameraUnavailableError, ImageReadError

DEPTH_UNIT_M = 0.001
IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg")


@dataclass
class Frame:
    """One camera frame: colour (H, W, 3) uint8 BGR, depth (H, W) m or None, time t (s)."""

    color: np.ndarray
    depth_m: np.ndarray | None
    t: float
    name: str = ""


class FrameSource(Protocol):
    def read(self, timeout_s: float = 1.0) -> Frame | None: ...

    def close(self) -> None: ...


# the smallest image side (px) the ring detector can work on
MIN_IMAGE_PX = 32


# the largest image (px) pegbot decodes: above any camera's (a D435i's colour is 2 Mpx)
MAX_IMAGE_PIXELS = 64 * 1024 * 1024
_PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _png_size(data: np.ndarray) -> tuple[int, int] | None:
    """A PNG's (width, height) px as its IHDR chunk claims them, None for any other file."""
    head = data[:24].tobytes()
    if len(head) < 24 or not head.startswith(_PNG_SIGNATURE) or head[12:16] != b"IHDR":
        return None
    return int.from_bytes(head[16:20], "big"), int.from_bytes(head[20:24], "big")


def _imread(path: Path, flags: int, what: str) -> np.ndarray:
    """The image file's bytes decoded by OpenCV (read here, so that a pipe is refused and
    OpenCV prints no warning of its own); ImageReadError when it is none, or smaller than
    MIN_IMAGE_PX a side."""
    if not path.exists():
        raise ImageReadError(path, "no such file")
    if not path.is_file():
        raise ImageReadError(path, "not a regular file (a folder, a pipe or a device?)")
    try:
        data = np.frombuffer(path.read_bytes(), dtype=np.uint8)
    except OSError as e:
        raise ImageReadError(path, f"cannot read: {e.strerror or e}") from None
    log = cv2.utils.logging
    level = log.getLogLevel()
    log.setLogLevel(log.LOG_LEVEL_SILENT)  # a broken file is our one-line error, not OpenCV's
    claimed = _png_size(data)
    if claimed is not None and claimed[0] * claimed[1] > MAX_IMAGE_PIXELS:
        raise ImageReadError(
            path,
            f"its header claims {claimed[0]}x{claimed[1]} px, more than any camera's image "
            f"({MAX_IMAGE_PIXELS} px): not an image of this robot's",
        )
    try:
        img = cv2.imdecode(data, flags) if data.size else None
    except cv2.error:
        img = None
    finally:
        log.setLogLevel(level)
    if img is None:
        raise ImageReadError(path, f"not a readable {what}")
    if min(img.shape[:2]) < MIN_IMAGE_PX:
        raise ImageReadError(
            path,
            f"{img.shape[1]}x{img.shape[0]} px: too small for the detector (at least {MIN_IMAGE_PX} a side)",
        )
    return img


def read_color(path: Path | str) -> np.ndarray:
    """A PNG/JPEG (grey or colour) as 8-bit BGR."""
    path = Path(path)
    img = _imread(path, cv2.IMREAD_UNCHANGED, "PNG or JPEG image")
    if img.dtype == np.uint16:
        img = (img / 257).astype(np.uint8)
    if img.ndim == 2:
        img = cv2.cvtColor(img, cv2.COLOR_GRAY2BGR)
    elif img.shape[2] == 4:
        img = cv2.cvtColor(img, cv2.COLOR_BGRA2BGR)
    return img


def read_depth(
    path: Path | str, shape: tuple[int, int] | None = None, unit_m: float = DEPTH_UNIT_M
) -> np.ndarray:
    """A 16-bit depth PNG (counts of `unit_m`, 0 = invalid) as metres; `shape` (H, W) checked."""
    path = Path(path)
    img = _imread(path, cv2.IMREAD_ANYDEPTH, "depth PNG")
    if img.dtype != np.uint16 or img.ndim != 2:
        raise ImageReadError(
            path, f"depth must be a single-channel 16-bit PNG in mm, got {img.dtype} {img.shape}"
        )
    if shape is not None and img.shape != tuple(shape):
        raise ImageReadError(
            path, f"depth is {img.shape[1]}x{img.shape[0]} px but the colour image is {shape[1]}x{shape[0]}"
        )
    return z16_depth_m(img, unit_m)


def write_depth(path: Path | str, depth_m: np.ndarray, unit_m: float = DEPTH_UNIT_M) -> None:
    """Depth (m) as a 16-bit PNG of `unit_m` counts (0 = invalid)."""
    counts = z16_counts(depth_m, unit_m)
    if not cv2.imwrite(str(path), counts):
        raise ImageReadError(path, "cannot write")


class ImageFileSource:
    """One colour image (and optional depth PNG), delivered once."""

    def __init__(self, color: Path | str, depth: Path | str | None = None):
        self.color_path, self.depth_path = Path(color), (Path(depth) if depth else None)
        self._done = False

    def read(self, timeout_s: float = 1.0) -> Frame | None:
        if self._done:
            return None
        self._done = True
        color = read_color(self.color_path)
        depth = read_depth(self.depth_path, color.shape[:2]) if self.depth_path else None
        return Frame(color, depth, time.monotonic(), self.color_path.name)

    def close(self) -> None:
        self._done = True


class FolderSource:
    """Every image of a folder in name order; `NAME.depth.png` or `NAME_depth.png` beside
    `NAME.png` is its depth."""

    def __init__(self, folder: Path | str):
        self.folder = Path(folder)
        if not self.folder.is_dir():
            raise ImageReadError(self.folder, "not a folder")
        self.items = [
            p
            for p in sorted(self.folder.iterdir())
            if p.suffix.lower() in IMAGE_SUFFIXES and not p.stem.endswith((".depth", "_depth"))
        ]
        if not self.items:
            raise ImageReadError(self.folder, "holds no PNG or JPEG images")
        self._it: Iterator[Path] = iter(self.items)

    def depth_for(self, color: Path) -> Path | None:
        for name in (f"{color.stem}.depth.png", f"{color.stem}_depth.png"):
            if (color.parent / name).is_file():
                return color.parent / name
        return None

    def read(self, timeout_s: float = 1.0) -> Frame | None:
        path = next(self._it, None)
        if path is None:
            return None
        return ImageFileSource(path, self.depth_for(path)).read()

    def close(self) -> None:
        self._it = iter(())


INTRINSICS_TOL_PX = 2.0  # the device's and the model's intrinsics may differ this much (px)


@dataclass(frozen=True)
class DeviceCalibration:
    """What a RealSense says of itself: colour and depth intrinsics (width, height px; fx,
    fy, cx, cy px; distortion model and coefficients) and the depth-to-colour extrinsic
    (rotation 3x3 row-major, translation m)."""

    color: dict
    depth: dict
    R_color_depth: list
    p_color_depth_m: list
    depth_scale_m: float

    def to_json(self) -> dict:
        return {
            "color": self.color,
            "depth": self.depth,
            "R_color_depth": self.R_color_depth,
            "p_color_depth_m": self.p_color_depth_m,
            "depth_scale_m": self.depth_scale_m,
        }

    def mismatches(
        self, color_intrinsics, depth_size: tuple[int, int], tol_px: float = INTRINSICS_TOL_PX
    ) -> list:
        """How the device differs from the model (robot.toml's colour intrinsics and depth
        profile size): one sentence each, empty when they agree."""
        out = []
        c = self.color
        if (c["width"], c["height"]) != tuple(color_intrinsics.size):
            out.append(f"colour stream {c['width']}x{c['height']}, robot.toml {color_intrinsics.size}")
        if (self.depth["width"], self.depth["height"]) != tuple(depth_size):
            out.append(
                f"depth stream {self.depth['width']}x{self.depth['height']}, robot.toml {tuple(depth_size)}"
            )
        for key, ours in (
            ("fx", color_intrinsics.fx),
            ("fy", color_intrinsics.fy),
            ("cx", color_intrinsics.cx),
            ("cy", color_intrinsics.cy),
        ):
            if abs(c[key] - ours) > tol_px:
                out.append(f"colour {key} {c[key]:.3f} px, robot.toml {ours:.3f} px")
        return out


def _intrinsics(stream_profile) -> dict:
    i = stream_profile.as_video_stream_profile().get_intrinsics()
    return {
        "width": int(i.width),
        "height": int(i.height),
        "fx": float(i.fx),
        "fy": float(i.fy),
        "cx": float(i.ppx),
        "cy": float(i.ppy),
        "model": str(i.model),
        "coeffs": [float(x) for x in i.coeffs],
    }


# what librealsense records to and plays back: a rosbag2 SQLite file (.db3, SDK 2.56 on),
# or a ROS 1 bag (.bag, the SDKs before)
REALSENSE_RECORDINGS = (".db3", ".bag")


def _rs():
    try:
        import pyrealsense2 as rs
    except ImportError:
        raise CameraError(
            "the RealSense source needs pyrealsense2: pip install 'pegbot[realsense]'"
        ) from None
    return rs


class RealSenseSource:
    """An Intel RealSense (D435i) with depth aligned to colour, through `pyrealsense2`: the
    colour stream at width x height, the depth stream at its own profile `depth_size`
    (its Min-Z depends on it: robot.toml's camera.depth.profile). `device` holds what the
    camera says of its own intrinsics and extrinsic (`DeviceCalibration`). With
    `record_to`, the raw streams also go to that file (librealsense's recorder; .db3 or
    .bag, REALSENSE_RECORDINGS); `playback` plays such a file back instead of a camera,
    every frame in turn, not in real time."""

    def __init__(
        self,
        width: int = 640,
        height: int = 480,
        fps: int = 30,
        depth_size: tuple[int, int] = (424, 240),
        record_to: Path | str | None = None,
        playback: Path | str | None = None,
    ):
        rs = self._rs = _rs()
        self.pipeline = rs.pipeline()
        config = rs.config()
        self.playback = None if playback is None else Path(playback)
        if self.playback is not None:
            if not self.playback.is_file():
                raise CameraError(f"RealSense recording {self.playback}: no such file")
            config.enable_device_from_file(str(self.playback), repeat_playback=False)
        else:
            config.enable_stream(rs.stream.color, width, height, rs.format.bgr8, fps)
            config.enable_stream(rs.stream.depth, int(depth_size[0]), int(depth_size[1]), rs.format.z16, fps)
            if record_to is not None:
                config.enable_record_to_file(str(record_to))
        try:
            profile = self.pipeline.start(config)
        except RuntimeError as e:
            if self.playback is not None:
                raise CameraError(f"cannot play {self.playback} back: {e}") from None
            raise CameraUnavailableError(
                f"cannot start the RealSense: {e}; is it plugged in (USB 3)?"
            ) from None
        if self.playback is not None:
            profile.get_device().as_playback().set_real_time(False)  # every frame, at our pace
        self.depth_scale_m = profile.get_device().first_depth_sensor().get_depth_scale()
        self.align = rs.align(rs.stream.color)
        color, depth = profile.get_stream(rs.stream.color), profile.get_stream(rs.stream.depth)
        ext = depth.get_extrinsics_to(color)
        R = np.array(ext.rotation, dtype=float).reshape(3, 3).T  # librealsense: column-major
        self.device = DeviceCalibration(
            _intrinsics(color),
            _intrinsics(depth),
            R.tolist(),
            [float(x) for x in ext.translation],
            float(self.depth_scale_m),
        )

    def read(self, timeout_s: float = 1.0) -> Frame | None:
        """The next frame; a recording played back gives None after its last."""
        if self.playback is not None:
            ok, frames = self.pipeline.try_wait_for_frames(int(timeout_s * 1000))
            if not ok:
                return None
        else:
            try:
                frames = self.pipeline.wait_for_frames(int(timeout_s * 1000))
            except RuntimeError as e:
                raise CameraError(f"no RealSense frame within {timeout_s} s: {e}") from None
        frames = self.align.process(frames)
        color = np.asanyarray(frames.get_color_frame().get_data()).copy()
        depth = z16_depth_m(np.asanyarray(frames.get_depth_frame().get_data()), self.depth_scale_m)
        return Frame(color, depth, time.monotonic(), "realsense")

    def close(self) -> None:
        self.pipeline.stop()
