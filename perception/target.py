"""The three-ring target: circle centres from a Hough backend, verified and refined on the
image's radial profile.

A candidate centre is kept when the image, unwrapped around it (`cv2.warpPolar`), shows at
least three dark rings, each dark all the way round. The rings' edges are then located to
sub-pixel precision along every ray, an ellipse is fitted to each edge, and the hole's
image is the intercept of the ellipse centres against their squared radii: under
perspective an ellipse's centre drifts from the projected circle centre in proportion to
the circle's squared size, so the intercept removes that bias. Units: px.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import cv2
import numpy as np

from pegbot.perception.hough import Circle, CircleBackend, HoughParams, SeedHough, to_gray

N_ANGLES = 360
_ANGLES = 2 * np.pi * np.arange(N_ANGLES) / N_ANGLES
_COS, _SIN = np.cos(_ANGLES), np.sin(_ANGLES)
RECENTRE_PX = 1.0  # unwrap again around the refined centre when it moved more than this
PROFILE_RAY_STEP = 2  # the radial profile is the median over every this many rays


@dataclass(frozen=True)
class TargetParams:
    """Tuning of the target stage."""

    hough: HoughParams = field(default_factory=HoughParams)
    group_distance_px: float = 6.0  # circles whose centres are this close are concentric
    max_candidates: int = 4
    min_ring_coverage: float = 0.65  # share of the rays on which a ring must be dark (the peg may hide some)
    min_ring_width_px: float = 1.5
    min_contrast_grey: float = 25.0
    refine_iterations: int = 2
    # the inner two rings' radii over the outer's, as printed (the packaged board's 11, 17 and
    # 23 mm; any print scale keeps them): three rings in other proportions are not the target
    ring_ratios: tuple[float, float] | None = (11.0 / 23.0, 17.0 / 23.0)
    ring_ratio_tol: float = 0.12  # relative: a view turned 35 degrees off the board's axis keeps them

    @classmethod
    def for_board(cls, board, **changes) -> TargetParams:
        """The parameters for a board (pegbot.models.board.BoardSpec): its rings' ratios."""
        r = board.ring_centre_radii_m
        return cls(ring_ratios=(r[0] / r[2], r[1] / r[2]), **changes)

    def ratios_match(self, radii_px) -> bool:
        """Whether three rings' radii (px, innermost first) stand in the print's ratios."""
        if self.ring_ratios is None:
            return True
        return all(
            abs(r / radii_px[2] - want) <= self.ring_ratio_tol * want
            for r, want in zip(radii_px[:2], self.ring_ratios, strict=True)
        )


@dataclass(frozen=True)
class Target:
    """The target found: hole centre uv (px, sub-pixel), ring radii (px, innermost first),
    confidence in [0, 1], and the fitted edge ellipses ((cx, cy), (major, minor), angle deg)."""

    uv: np.ndarray
    radii_px: tuple[float, float, float]
    confidence: float
    ellipses: list = field(default_factory=list)

    def to_json(self) -> dict:
        return {"uv": self.uv.tolist(), "radii_px": list(self.radii_px), "confidence": self.confidence}


@dataclass(frozen=True)
class Detection:
    """What the detector saw: the target (None when not found) and every circle."""

    target: Target | None
    circles: list[Circle]
    elapsed_s: float

    @property
    def found(self) -> bool:
        return self.target is not None


def _group(circles: list[Circle], distance_px: float) -> list[tuple[np.ndarray, float]]:
    """Concentric groups: (centre, total votes), strongest first."""
    groups: list[list[Circle]] = []
    for c in sorted(circles, key=lambda c: -c.votes):
        for g in groups:
            if np.hypot(g[0].u - c.u, g[0].v - c.v) <= distance_px:
                g.append(c)
                break
        else:
            groups.append([c])
    out = []
    for g in groups:
        w = np.array([c.votes for c in g])
        uv = np.array([[c.u, c.v] for c in g])
        out.append(((w[:, None] * uv).sum(0) / w.sum(), float(w.sum())))
    return sorted(out, key=lambda x: -x[1])


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """[start, end) of each run of True."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1), strict=True))


def _row_min(a: np.ndarray) -> np.ndarray:
    """a.min(axis=1) of a float32 image (cv2.reduce: 2.5x faster than numpy on 360 short rows)."""
    return cv2.reduce(a, 1, cv2.REDUCE_MIN)[:, 0]


def _crossings(rows: np.ndarray, windows: list[tuple[int, int, bool]]) -> np.ndarray:
    """Sub-pixel radius (px) on each row where the intensity crosses its mid level between
    columns lo and hi, going dark -> light when `rising`, for each window (lo, hi, rising):
    (windows, rows), NaN where there is none. All windows in one pass: each is padded to
    the widest by repeating its last column (no crossing there, the same min and max)."""
    lo = np.array([w[0] for w in windows])
    n = np.maximum(np.minimum([w[1] for w in windows], rows.shape[1]) - lo, 0)
    rising = np.array([w[2] for w in windows])
    steps = np.arange(max(int(n.max()), 2))
    cols = lo[:, None] + np.minimum(steps[None, :], np.maximum(n - 1, 0)[:, None])
    seg = rows[:, np.minimum(cols, rows.shape[1] - 1)]
    lo_v, hi_v = seg.min(axis=2), seg.max(axis=2)
    level = 0.5 * (lo_v + hi_v)
    above = seg > level[..., None]
    change = np.where(rising[:, None], above[..., 1:] & ~above[..., :-1], ~above[..., 1:] & above[..., :-1])
    has = change.any(axis=2)
    j = np.argmax(change, axis=2)
    a = np.take_along_axis(seg, j[..., None], axis=2)[..., 0]
    b = np.take_along_axis(seg, np.minimum(j + 1, np.maximum(n - 1, 0))[..., None], axis=2)[..., 0]
    den = b - a
    frac = np.divide(level - a, den, out=np.full_like(den, 0.5), where=den != 0)
    out = lo + j + np.clip(frac, 0.0, 1.0)
    return np.where(has & ((hi_v - lo_v) > 10.0) & (n >= 2), out, np.nan).T


# Of a ring's rays inside the image, at least this share must be clear of the ignored
# pixels (the peg, seen from behind, points at the hole and hides a wide sector of the
# inner ring) for the ring to be judged.
MIN_SEEN_SHARE = 0.25


# An edge's ellipse centre this far (px) from the line through the others' (against their
# squared radii) is left out: an edge mostly hidden (the hole behind the peg) fits a short
# arc, and its centre can be tens of pixels off.
EDGE_OUTLIER_PX = 1.5
MIN_EDGES = 3


def centre_intercept(cs: np.ndarray, rs: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The hole's image (px): the intercept at radius 0 of the edges' ellipse centres `cs`
    (N, 2) against their squared radii `rs` (px), weighted by `w` (their rays), after leaving
    out, one at a time and worst first, each edge more than EDGE_OUTLIER_PX off the others'
    line while more than MIN_EDGES remain. Returns (centre, the edges kept)."""
    kept = np.ones(len(cs), bool)
    A = np.stack([np.ones_like(rs), rs**2], 1)
    while True:
        sw = np.sqrt(w[kept])[:, None]
        coef, *_ = np.linalg.lstsq(A[kept] * sw, cs[kept] * sw, rcond=None)
        miss = np.linalg.norm(cs - A @ coef, axis=1)
        worst = int(np.argmax(np.where(kept, miss, -1.0)))
        if miss[worst] <= EDGE_OUTLIER_PX or kept.sum() <= MIN_EDGES:
            return coef[0], kept
        kept[worst] = False


# A shadow across the rings (the arm's, from a lamp above) darkens the paper between them
# below the level of the lit rings: a ray is then levelled by its own light, each sample
# mapped between the darkest and the brightest seen within a window along the ray (its
# half-width this share of the outermost dark run's radius: a ring and a gap in the
# print's proportions are a quarter of the outer ring's radius). A window holding less
# than LEVEL_MIN_SPAN_SHARE of the image's contrast (inside the hole, on bare paper) is
# mapped by the image's deciles instead: levelling must not blow a faint edge up into a ring.
# On a bare wall, levelled noise and gradients made rings (GL episode 74 of seed 0): no
# window of less than LEVEL_MIN_SPAN_GREY is stretched, and no ray is levelled where the
# rays' median profile has less than the detector's min_contrast_grey (a shadow leaves the
# rings in it; a bare wall's noise at a high gain spans more than LEVEL_MIN_SPAN_GREY in a
# window and, levelled, made three rings in the print's ratios: episode 9 of seed 5).
LEVEL_WINDOW_SHARE = 0.2
LEVEL_MIN_SPAN_SHARE = 0.35
LEVEL_MIN_SPAN_GREY = 20.0  # nor less than this (grey): a bare wall's noise and gradient
# the print's rings are equally wide: three levelled rings wider than each other by more
# than this are not the target (a thin sticker's rings and a page's edge)
LEVEL_RING_WIDTH_RATIO = 2.0


def levelled(polar: np.ndarray, seen: np.ndarray, half_width_px: int) -> np.ndarray:
    """`polar` (rows: rays, columns: radius, grey) with each sample mapped to 0-255 between
    the darkest and brightest seen sample within `half_width_px` (px) along its ray; unseen
    samples (`seen` false) never set a window's bounds."""
    kernel = np.ones((1, 2 * int(half_width_px) + 1), np.uint8)
    hi = cv2.dilate(np.where(seen, polar, -1.0).astype(np.float32), kernel)
    lo = cv2.erode(np.where(seen, polar, 1e4).astype(np.float32), kernel)
    span = hi - lo
    g_lo, g_hi = _deciles(polar[seen]) if seen.any() else (0.0, 255.0)
    g_span = max(g_hi - g_lo, 1.0)
    flat = span < max(LEVEL_MIN_SPAN_SHARE * g_span, LEVEL_MIN_SPAN_GREY)
    lo = np.where(flat, g_lo, lo)
    span = np.where(flat, g_span, span)
    return np.clip(255.0 * (polar - lo) / span, 0.0, 255.0).astype(np.float32)


def _deciles(profile: np.ndarray) -> tuple[float, float]:
    """The 10th and 90th percentiles of a finite 1-D profile: np.percentile's linear
    interpolation (numpy 2's `_lerp`), step for step, on Python floats; np.percentile's
    own overhead is a hundred times this arithmetic."""
    a = np.sort(profile).tolist()
    out = []
    for q in (10 / 100, 90 / 100):
        v = (len(a) - 1) * q
        i = math.floor(v)
        g = v - i
        lo, hi = a[i], a[min(i + 1, len(a) - 1)]
        d = hi - lo
        out.append(hi - d * (1 - g) if g >= 0.5 else lo + d * g)
    return out[0], out[1]


def _column_nanmedian(a: np.ndarray) -> np.ndarray:
    """np.nanmedian(a, axis=0), NaN for a column without a finite value, from one sort (a
    fifth of np.median's time on a (180, 200) array: it partitions column by column)."""
    s = np.sort(a, axis=0)  # NaN last
    n = np.sum(np.isfinite(a), axis=0) if np.isnan(s[-1]).any() else np.full(a.shape[1], a.shape[0])
    cols = np.arange(a.shape[1])
    lo, hi = np.maximum(n - 1, 0) // 2, np.minimum(n // 2, a.shape[0] - 1)
    return np.where(n > 0, 0.5 * (s[lo, cols] + s[hi, cols]), np.nan)


class TargetDetector:
    """Finds the three-ring target in grey or colour images."""

    def __init__(self, backend: CircleBackend | None = None, params: TargetParams | None = None):
        self.backend = backend or SeedHough()
        self.params = params or TargetParams()

    def detect(self, image: np.ndarray, ignore: np.ndarray | None = None) -> Detection:
        """The target in `image`; pixels where `ignore` (H, W bool) is set, such as the arm's
        own peg in front of the board, count as unseen."""
        t0 = time.perf_counter()
        gray = to_gray(image)
        ignore = None if ignore is None else np.asarray(ignore, dtype=bool)
        circles = self.backend.detect(gray, self.params.hough)
        target = None
        candidates = _group(circles, self.params.group_distance_px)[: self.params.max_candidates]
        gray_f = gray.astype(np.float32) if candidates else None  # the unwrapping interpolates
        for centre, _ in candidates:
            target = self._verify_and_refine(gray_f, centre, ignore)
            if target is not None:
                break
        return Detection(target, circles, time.perf_counter() - t0)

    # ------------------------------------------------------------------ stages
    def _polar(self, gray_f: np.ndarray, centre: np.ndarray, r_max: float, ignore=None):
        """Image unwrapped around `centre`: rows = angles (N_ANGLES), columns = radius (1 px)."""
        R = int(np.ceil(r_max))
        flags = cv2.WARP_POLAR_LINEAR | cv2.INTER_LINEAR | cv2.WARP_FILL_OUTLIERS
        polar = cv2.warpPolar(gray_f, (R, N_ANGLES), (float(centre[0]), float(centre[1])), R, flags)
        H, W = gray_f.shape
        rr = np.arange(R, dtype=np.float32)
        x0, x1 = int(max(0, centre[0] - R)), int(min(W, centre[0] + R + 1))
        y0, y1 = int(max(0, centre[1] - R)), int(min(H, centre[1] + R + 1))
        inside = np.ones((N_ANGLES, R), bool)
        if x0 == 0 or y0 == 0 or x1 == W or y1 == H:  # some rays may leave the image
            # a ray's x and y are monotonic in r: it stays in the image if both its ends do
            ends = rr[[0, -1]][None, :]
            x, y = centre[0] + ends * _COS[:, None], centre[1] + ends * _SIN[:, None]
            leaving = ~((x >= 0) & (x <= W - 1) & (y >= 0) & (y <= H - 1)).all(axis=1)
            x = centre[0] + rr[None, :] * _COS[leaving, None]
            y = centre[1] + rr[None, :] * _SIN[leaving, None]
            inside[leaving] = (x >= 0) & (x <= W - 1) & (y >= 0) & (y <= H - 1)
        seen = inside
        if ignore is not None and ignore[y0:y1, x0:x1].any():
            # the ignored pixels unwrapped the same way, each sample taking its nearest pixel
            flags = cv2.WARP_POLAR_LINEAR | cv2.INTER_NEAREST | cv2.WARP_FILL_OUTLIERS
            hidden = cv2.warpPolar(
                ignore.view(np.uint8), (R, N_ANGLES), (float(centre[0]), float(centre[1])), R, flags
            )
            seen = inside & (hidden == 0)
        return polar, inside, seen

    def _rings(self, polar: np.ndarray, inside: np.ndarray, seen: np.ndarray | None = None):
        """Dark rings on the radial profile: [(r_in, r_out)], and the contrast (grey).
        `inside`: polar samples within the image; `seen`: those not ignored (an occluder in
        front of the board hides part of a ring without making it a partial ring)."""
        seen = inside if seen is None else seen
        p = self.params
        n_valid = inside.shape[1]  # the radii at which enough of the rays are in the image
        if not inside.all():
            enough = np.mean(inside, axis=0) >= p.min_ring_coverage
            n_valid = n_valid if enough.all() else int(np.argmin(enough))
        step = PROFILE_RAY_STEP  # the profile locates the rings to a pixel: every other ray is enough
        rays, rays_seen = polar[::step, :n_valid], seen[::step, :n_valid]
        if not rays_seen.all():
            rays = np.where(rays_seen, rays, np.nan)
        profile = _column_nanmedian(rays).astype(float)
        known = np.isfinite(profile)
        if profile.size < 8 or known.sum() < 8:
            return [], 0.0, None
        if not known.all():  # radii hidden on every ray: bridge them
            r = np.arange(n_valid)
            profile = np.interp(r, r[known], profile[known])
        lo_v, hi_v = _deciles(profile)
        contrast = float(hi_v - lo_v)
        if contrast < p.min_contrast_grey:
            return [], contrast, None
        level = 0.5 * (lo_v + hi_v)
        rings = []
        for s, e in _runs(profile < level):
            if s == 0 or e >= profile.size or (e - s) < p.min_ring_width_px:
                continue  # the hole (dark from the centre), or cut by the profile's end
            # dark somewhere near the ring on most rays (an ellipse wobbles about its median radius)
            w = e - s
            lo, hi = max(1, s - w), min(profile.size, e + w)
            rays = seen[:, lo:hi].all(axis=1)
            in_image = inside[:, lo:hi].all(axis=1)
            if rays.sum() < MIN_SEEN_SHARE * in_image.sum() or not rays.any():
                continue  # mostly hidden: not enough of it seen to tell
            coverage = np.mean(_row_min(polar[:, lo:hi])[rays] < level) * in_image.mean()
            if coverage >= p.min_ring_coverage:
                rings.append((int(s), int(e)))
        runs = _runs(profile < level)
        hole = bool(runs and runs[0][0] == 0)
        return rings, contrast, (level, hole, int(runs[0][1]) if hole else 0)

    def _first_triple(self, rings) -> int | None:
        """The first of three successive dark rings in the print's proportions: a dark run
        inside them (the hole's rim around the peg, a shadow) is not one of them."""
        for k in range(len(rings) - 2):
            if self.params.ratios_match([0.5 * (s + e) for s, e in rings[k : k + 3]]):
                return k
        return None

    def _verify_and_refine(self, gray_f: np.ndarray, centre: np.ndarray, ignore=None) -> Target | None:
        p = self.params
        r_max = p.hough.r_max * 1.15
        centre = np.asarray(centre, dtype=float)
        best = None
        level_px = None  # the levelling window's half-width (px) once a shadow asked for it
        for _ in range(p.refine_iterations):
            polar, in_image, inside = self._polar(gray_f, centre, r_max, ignore)
            if level_px is not None:
                polar = levelled(polar, inside, level_px)
            rings, contrast, info = self._rings(polar, in_image, inside)
            first = self._first_triple(rings)
            if first is None and level_px is None and contrast >= p.min_contrast_grey:
                r_outer = rings[-1][1] if rings else polar.shape[1] / 2
                level_px = max(3, round(LEVEL_WINDOW_SHARE * r_outer))
                polar = levelled(polar, inside, level_px)
                rings, contrast, info = self._rings(polar, in_image, inside)
                first = self._first_triple(rings)
            if first is not None and level_px is not None:
                widths = [e - s for s, e in rings[first : first + 3]]
                if max(widths) > LEVEL_RING_WIDTH_RATIO * min(widths):
                    first = None
            if first is None:
                return best
            hole_end = info[2] if info is not None and info[1] else 0
            inner = rings[first - 1][1] if first > 0 else hole_end
            rings = rings[first : first + 3]
            windows = []  # per edge: the columns (radii, px) to search and its direction
            if first == 0 and hole_end > 2:
                windows.append((1, (hole_end + rings[0][0]) // 2 + 1, True))
            for k, (s, e) in enumerate(rings):
                prev_e = rings[k - 1][1] if k > 0 else inner
                next_s = rings[k + 1][0] if k + 1 < len(rings) else min(polar.shape[1], e + (e - s) + 4)
                mid = (s + e) // 2
                windows.append(((prev_e + s) // 2, mid + 1, False))
                windows.append((mid, min(polar.shape[1], (e + next_s) // 2 + 1), True))
            edges = _crossings(polar, windows)  # per edge: the radius (px) of the edge on every ray
            fits = []
            for radii, (lo, hi, _) in zip(edges, windows, strict=True):
                # the rays on which the edge was found, its whole window seen: an occluder or
                # the image's border in the window shifts the crossing's level, or is the edge
                ray = np.flatnonzero(np.isfinite(radii) & inside[:, lo:hi].all(axis=1))
                if ray.size < 20:
                    continue
                r = radii[ray]
                pts = np.stack([centre[0] + r * _COS[ray], centre[1] + r * _SIN[ray]], 1)
                ell = cv2.fitEllipse(pts.astype(np.float32))
                fits.append((ell, int(ray.size)))
            if len(fits) < 4:
                return best
            cs = np.array([f[0][0] for f in fits])
            rs = np.array([0.25 * (f[0][1][0] + f[0][1][1]) for f in fits])
            w = np.array([f[1] for f in fits], dtype=float)
            new_centre, kept = centre_intercept(cs, rs, w)
            fits = [f for f, k in zip(fits, kept, strict=True) if k]
            coverage = np.isfinite(edges).mean(axis=1).min()
            confidence = float(np.clip(coverage, 0, 1) * np.clip(contrast / (3 * p.min_contrast_grey), 0, 1))
            ring_radii = tuple(float(0.5 * (s + e)) for s, e in rings)
            # ring radii from the fitted edges when both edges of a ring were fitted
            best = Target(new_centre, ring_radii, confidence, [f[0] for f in fits])
            if np.hypot(*(new_centre - centre)) < RECENTRE_PX:
                break
            centre = new_centre
        return best
