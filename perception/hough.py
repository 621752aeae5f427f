"""Circle Hough transforms behind one interface: the seed's gradient-voting transform
(vectorised numpy/OpenCV) and OpenCV's `cv2.HoughCircles`.

Image coordinates in px: u to the right, v down, origin at the top-left pixel's centre.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np


@dataclass(frozen=True)
class Circle:
    """A circle found in an image: centre (u, v) px, radius r px, its votes (a support
    score), and the polarity of its edge (+1: darker inside, -1: lighter inside, 0: unknown)."""

    u: float
    v: float
    r: float
    votes: float
    polarity: int = 0


@dataclass(frozen=True)
class HoughParams:
    """Radius range (px) and tuning of the transforms."""

    r_min: float = 10.0
    r_max: float = 180.0
    canny_low: float = 30.0
    canny_high: float = 90.0
    blur_sigma_px: float = 1.0
    min_centre_distance_px: float = 6.0
    max_centres: int = 8
    min_support: float = 0.35  # a circle's votes over its circumference (px), 0..1
    radius_step_px: float = 4.0  # radius sampling of the votes (px of the full image)


class CircleBackend(Protocol):
    name: str

    def detect(self, gray: np.ndarray, params: HoughParams) -> list[Circle]: ...


def to_gray(image: np.ndarray) -> np.ndarray:
    """8-bit grey from grey or BGR(A) input."""
    if image.ndim == 2:
        gray = image
    elif image.shape[2] == 4:
        gray = cv2.cvtColor(image, cv2.COLOR_BGRA2GRAY)
    else:
        gray = cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
    if gray.dtype != np.uint8:
        gray = cv2.normalize(gray, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
    return gray


def _edge_pixels(gray: np.ndarray, params: HoughParams, scale: int):
    """The Canny edge pixels of `gray` shrunk `scale` times and blurred (sigma px over the
    scale): ((H, W) of that image, their columns, rows, and gradient directions (cos, sin));
    None without edges."""
    img = (
        cv2.resize(gray, None, fx=1 / scale, fy=1 / scale, interpolation=cv2.INTER_AREA)
        if scale > 1
        else gray
    )
    sigma = params.blur_sigma_px / scale
    if sigma > 0.3:
        img = cv2.GaussianBlur(img, (0, 0), sigma)
    gx = cv2.Sobel(img, cv2.CV_32F, 1, 0, ksize=3)
    gy = cv2.Sobel(img, cv2.CV_32F, 0, 1, ksize=3)
    edges = cv2.Canny(img, params.canny_low, params.canny_high, L2gradient=True)
    found = cv2.findNonZero(edges)  # row by row, as np.nonzero, at a tenth of its time
    if found is None:
        return None
    xs, ys = found.reshape(-1, 2).T
    gxe, gye = gx[ys, xs], gy[ys, xs]
    mag = np.hypot(gxe, gye) + 1e-9
    return img.shape, xs, ys, gxe / mag, gye / mag


class SeedHough:
    """The seed's transform: Sobel gradients; every edge pixel votes, for every radius R in
    [r_min, r_max], at x - R cos(theta), y - R sin(theta) and at x + R cos(theta), ... (both
    edge polarities of a dark ring on a light board). Votes fall into a (v, u, R)
    accumulator; its centre plane (summed over R) is searched for peaks with non-maximum
    suppression, and the R axis at each peak gives that centre's circles.

    For speed the voting runs on a half-resolution image when the radii allow it; the
    centres are then at half-pixel precision (the target stage refines them)."""

    name = "hough"

    def detect(self, gray: np.ndarray, params: HoughParams) -> list[Circle]:
        scale = 2 if params.r_min >= 8 else 1
        edges = _edge_pixels(to_gray(gray), params, scale)
        if edges is None:
            return []
        (H, W), xs, ys, c, s = edges
        step = max(1, int(params.radius_step_px / scale))
        radii = np.arange(
            max(2, int(np.floor(params.r_min / scale))), int(np.ceil(params.r_max / scale)) + 1, step
        )
        nR = radii.size
        # Votes (edge, polarity, radius) -> centre. Polarity +1 votes against the gradient
        # (an edge that is darker inside), -1 along it (lighter inside).
        rf = radii.astype(np.float32)[None, :]
        rc, rs = rf * c.astype(np.float32)[:, None], rf * s.astype(np.float32)[:, None]
        xs32, ys32 = xs.astype(np.float32)[:, None], ys.astype(np.float32)[:, None]
        # columns: nR votes of polarity +1, then nR of polarity -1
        xc, yc = np.empty((xs.size, 2 * nR), np.float32), np.empty((xs.size, 2 * nR), np.float32)
        np.subtract(xs32, rc, out=xc[:, :nR])
        np.add(xs32, rc, out=xc[:, nR:])
        np.subtract(ys32, rs, out=yc[:, :nR])
        np.add(ys32, rs, out=yc[:, nR:])
        xc, yc = np.rint(xc, out=xc).astype(np.int32).ravel(), np.rint(yc, out=yc).astype(np.int32).ravel()
        flat = yc * W + xc
        # a bin for votes off the image (negative coordinates wrap to large unsigned ones)
        flat[(xc.view(np.uint32) >= W) | (yc.view(np.uint32) >= H)] = H * W
        centre_acc = np.bincount(flat, minlength=H * W + 1)[:-1].reshape(H, W).astype(np.float32)
        smooth = cv2.GaussianBlur(centre_acc, (0, 0), 1.0)
        nms = max(1, int(round(params.min_centre_distance_px / scale)))
        dil = cv2.dilate(smooth, np.ones((2 * nms + 1, 2 * nms + 1), np.uint8))
        floor_votes = 0.25 * params.min_support * 2 * np.pi * radii[0]
        maxima = cv2.findNonZero(((smooth >= dil) & (smooth >= floor_votes)).view(np.uint8))
        if maxima is None:
            return []
        peaks = maxima.reshape(-1, 2)[:, ::-1]  # (v, u)
        peaks = peaks[np.argsort(-smooth[peaks[:, 0], peaks[:, 1]])[: params.max_centres]]
        # The accumulator's R axis at each peak: votes that land within 1 px of it.
        label = np.zeros(H * W + 1, np.uint8)  # the last bin: off the image
        grid = label[:-1].reshape(H, W)
        for k, (py, px) in enumerate(peaks[::-1]):
            grid[max(0, py - 1) : py + 2, max(0, px - 1) : px + 2] = len(peaks) - k
        lab = label.take(flat).reshape(xs.size, 2 * nR)
        # each labelled vote's row (edge pixel) and column (polarity * nR + radius index)
        voted = cv2.findNonZero(lab)
        if voted is None:
            return []
        col, row = voted.reshape(-1, 2).T
        key = (lab[row, col].astype(np.intp) - 1) * 2 * nR + col
        hists = np.bincount(key, minlength=len(peaks) * 2 * nR).reshape(len(peaks), 2, nR).astype(np.float32)
        hists = (hists + 0.5 * np.roll(hists, 1, axis=-1) + 0.5 * np.roll(hists, -1, axis=-1)) / 2.0
        support = hists * step / (2 * np.pi * radii)
        local_max = (support >= np.roll(support, 1, axis=-1)) & (support >= np.roll(support, -1, axis=-1))
        circles = []
        for k, pi, i in np.argwhere(local_max & (support >= params.min_support)):
            h = hists[k, pi]
            d = 0.0
            if 0 < i < nR - 1:
                den = h[i - 1] - 2 * h[i] + h[i + 1]
                d = 0.5 * (h[i - 1] - h[i + 1]) / den if den != 0 else 0.0
            py, px = peaks[k]
            circles.append(
                Circle(
                    float(px * scale),
                    float(py * scale),
                    float((radii[i] + d) * scale),
                    float(h[i]),
                    1 - 2 * int(pi),
                )
            )
        return circles


class OpenCVHough:
    """`cv2.HoughCircles` with HOUGH_GRADIENT_ALT (centres may repeat, so concentric circles
    survive: min distance 1 px) or HOUGH_GRADIENT (one circle per centre; tuned on the
    benchmark's set: dp 1.5, min distance 8 px, accumulator threshold 30)."""

    max_circles = 60

    def __init__(self, method: int = cv2.HOUGH_GRADIENT_ALT):
        self.method = method
        self.name = "opencv" if method == cv2.HOUGH_GRADIENT_ALT else "opencv-gradient"

    def detect(self, gray: np.ndarray, params: HoughParams) -> list[Circle]:
        gray = to_gray(gray)
        if params.blur_sigma_px > 0.3:
            gray = cv2.GaussianBlur(gray, (0, 0), params.blur_sigma_px)
        if self.method == cv2.HOUGH_GRADIENT_ALT:
            found = cv2.HoughCircles(
                gray,
                cv2.HOUGH_GRADIENT_ALT,
                dp=1.5,
                minDist=1,
                param1=params.canny_high * 2,
                param2=0.6,
                minRadius=int(params.r_min),
                maxRadius=int(params.r_max),
            )
        else:
            found = cv2.HoughCircles(
                gray,
                cv2.HOUGH_GRADIENT,
                dp=1.5,
                minDist=8,
                param1=100,
                param2=30,
                minRadius=int(params.r_min),
                maxRadius=int(params.r_max),
            )
        if found is None:
            return []
        # OpenCV returns circles strongest first but without their votes: rank them.
        circles = found[0][: self.max_circles]
        n = len(circles)
        return [Circle(float(u), float(v), float(r), float(n - i), 0) for i, (u, v, r) in enumerate(circles)]


BACKENDS = {"hough": SeedHough, "opencv": OpenCVHough}


def make_backend(name: str) -> CircleBackend:
    """'hough' (the seed's transform) or 'opencv' (cv2.HoughCircles, HOUGH_GRADIENT_ALT)."""
    try:
        return BACKENDS[name]()
    except KeyError:
        raise ValueError(f"unknown Hough backend {name!r}; choose one of {sorted(BACKENDS)}") from None
