"""Lower bounds on signed distances between convex collision shapes, from separating axes.

For convex sets A and B and any unit direction n, the gap along n,
``|n . (c_B - c_A)| - e_A(n) - e_B(n)`` (each shape's extent e(n), the largest
``n . (x - c)`` over its points), is at most their signed distance: when apart, their
distance is at least their projections' gap; when overlapping, their penetration depth is at
most the overlap along n. `SweepBounds` takes the largest gap over a few axes (the line
between the centres, each shape's own axes) for every pair SceneGraph would compute between
the arm and the rest of a scene, at many arm positions at once, so that a collision sweep
asks SceneGraph only where a bound does not already settle the answer. Lengths in m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit
from pydrake.geometry import Box, Capsule, Cylinder, Sphere


@dataclass(frozen=True)
class ConvexExtent:
    """A convex shape's extent along a direction n (unit, in its frame's axes R):
    ``sum_i h_i |n . R e_i| + disk * sqrt(1 - (n . R e_z)^2) + ball`` (m). A box is its
    half-sizes h; a cylinder h = (0, 0, half-length) with its radius as `disk`; a sphere its
    radius as `ball`; a capsule h = (0, 0, half-length) with its radius as `ball`."""

    h: tuple[float, float, float]
    disk: float = 0.0
    ball: float = 0.0

    @property
    def radius(self) -> float:
        """The radius (m) of the smallest sphere about its centre that holds it."""
        return float(np.hypot(np.linalg.norm(self.h), self.disk) + self.ball)

    @classmethod
    def of_shape(cls, shape) -> ConvexExtent | None:
        """The extent of a Drake Box, Cylinder, Sphere or Capsule; None for any other shape."""
        if isinstance(shape, Box):
            return cls((shape.width() / 2, shape.depth() / 2, shape.height() / 2))
        if isinstance(shape, Cylinder):
            return cls((0.0, 0.0, shape.length() / 2), disk=shape.radius())
        if isinstance(shape, Sphere):
            return cls((0.0, 0.0, 0.0), ball=shape.radius())
        if isinstance(shape, Capsule):
            return cls((0.0, 0.0, shape.length() / 2), ball=shape.radius())
        return None


@njit(cache=True, nogil=True, error_model="numpy")
def _axis(X_WG, r, a, X_WS, g, k, d0, d1, d2, norm):
    """The k-th axis tried (unit, world): the still shape's three, the moving one's three,
    the centres' line."""
    if k < 3:
        return X_WS[g, 0, k], X_WS[g, 1, k], X_WS[g, 2, k]
    if k < 6:
        return X_WG[r, a, 0, k - 3], X_WG[r, a, 1, k - 3], X_WG[r, a, 2, k - 3]
    return d0 / norm, d1 / norm, d2 / norm


@njit(cache=True, nogil=True, error_model="numpy")
def row_bounds(X_WG, X_WS, pair_a, pair_s, h, disk, ball, radius, cap):
    """At each of N rows, the smallest of the pairs' gaps (m, at most `cap`): the moving
    shapes' poses X_WG (N, moving, 4, 4), the still ones' X_WS (still, 4, 4); pair p is
    moving shape pair_a[p] against still shape pair_s[p]; h (shapes, 3), disk, ball and
    radius (shapes,) list the moving shapes first. A pair's gap is the largest over seven
    axes (the still shape's, the moving one's, the centres' line), each shape's extent
    along n being ``sum_i h_i |n . R e_i| + disk sqrt(1 - (n . R e_z)^2) + ball``. A pair
    whose bounding spheres are already as far apart as the row's smallest gap so far is
    skipped, and its axes are tried only until one reaches it; each row starts from the
    pair closest in the row before."""
    n_rows, moving, n_pairs = X_WG.shape[0], X_WG.shape[1], pair_a.shape[0]
    out = np.full(n_rows, cap)
    first = 0
    for r in range(n_rows):
        low, closest = cap, first
        for i in range(n_pairs):
            p = first + i if first + i < n_pairs else first + i - n_pairs
            a, g = pair_a[p], pair_s[p]
            s = moving + g
            d0 = X_WS[g, 0, 3] - X_WG[r, a, 0, 3]
            d1 = X_WS[g, 1, 3] - X_WG[r, a, 1, 3]
            d2 = X_WS[g, 2, 3] - X_WG[r, a, 2, 3]
            reach = low + radius[a] + radius[s]  # the spheres' gap reaches low beyond this
            square = d0 * d0 + d1 * d1 + d2 * d2
            if reach > 0.0 and square >= reach * reach:
                continue
            norm = np.sqrt(square)
            gap = -np.inf
            for k in range(7 if norm > 0.0 else 6):
                n0, n1, n2 = _axis(X_WG, r, a, X_WS, g, k, d0, d1, d2, norm)
                along = abs(n0 * d0 + n1 * d1 + n2 * d2) - ball[a] - ball[s]
                c_a = c_s = 0.0
                for j in range(3):
                    c_a = n0 * X_WG[r, a, 0, j] + n1 * X_WG[r, a, 1, j] + n2 * X_WG[r, a, 2, j]
                    c_s = n0 * X_WS[g, 0, j] + n1 * X_WS[g, 1, j] + n2 * X_WS[g, 2, j]
                    along -= h[a, j] * abs(c_a) + h[s, j] * abs(c_s)
                along -= disk[a] * np.sqrt(max(1.0 - c_a * c_a, 0.0)) + disk[s] * np.sqrt(
                    max(1.0 - c_s * c_s, 0.0)
                )
                gap = max(gap, along)
                if gap >= low:
                    break
            if gap < low:
                low, closest = gap, p
        out[r], first = low, closest
    return out


class SweepBounds:
    """Lower bounds on the smallest signed distance between the moving geometries (those on
    `bodies`, whose poses in the world a caller gives at each sample) and the still ones,
    over the pairs SceneGraph's `inspector` does not filter. A pair with a shape other than a
    box, cylinder, sphere or capsule has no bound (-inf). Distances beyond `cap_m` are `cap_m`."""

    def __init__(self, inspector, moving: dict, still: list, cap_m: float):
        """`moving` maps each moving geometry's id to the index of its body; `still` lists
        the rest's ids."""
        self.cap_m = float(cap_m)
        self._ids = list(moving)
        self._body = np.array([moving[g] for g in self._ids], dtype=int)
        self._X_bG = np.array([inspector.GetPoseInFrame(g).GetAsMatrix4() for g in self._ids])
        self._still = list(still)
        pairs = [
            (a, s)
            for a, ga in enumerate(self._ids)
            for s, gs in enumerate(self._still)
            if not inspector.CollisionFiltered(ga, gs)
        ]
        self._pairs = np.array(pairs, dtype=int).reshape(-1, 2)
        shapes = [ConvexExtent.of_shape(inspector.GetShape(g)) for g in self._ids + self._still]
        self._bounded = all(
            shapes[a] is not None and shapes[len(self._ids) + s] is not None for a, s in pairs
        )
        flat = [s or ConvexExtent((0.0, 0.0, 0.0)) for s in shapes]
        self._h = np.array([s.h for s in flat])
        self._disk = np.array([s.disk for s in flat])
        self._ball = np.array([s.ball for s in flat])
        self._radius = np.array([s.radius for s in flat])
        self._X_WS = None

    def set_still_poses(self, query_object) -> None:
        """Read the still geometries' poses in the world from a SceneGraph query object."""
        self._X_WS = np.array([query_object.GetPoseInWorld(g).GetAsMatrix4() for g in self._still])

    def lower_bounds(self, X_W_body: np.ndarray) -> np.ndarray:
        """At each of N samples, given its bodies' poses in the world X_W_body (N, bodies,
        4, 4): a lower bound (m, at most cap_m) on the smallest signed distance of any
        unfiltered moving-still pair; (N,). -inf everywhere with a pair it cannot bound."""
        if not self._bounded:
            return np.full(len(X_W_body), -np.inf)
        if not len(self._pairs):
            return np.full(len(X_W_body), self.cap_m)
        X_WG = np.ascontiguousarray(X_W_body[:, self._body] @ self._X_bG)
        return row_bounds(
            X_WG,
            self._X_WS,
            self._pairs[:, 0],
            self._pairs[:, 1],
            self._h,
            self._disk,
            self._ball,
            self._radius,
            self.cap_m,
        )
