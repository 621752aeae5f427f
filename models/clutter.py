"""What else the camera sees: things on the board's face and on a wall behind it, and the
desk's grain, as visual geometry (no collision: the arm never reaches them).

Items, each on a surface: "board" at (x_H, y_H) on the board's face (m, frame H), "wall"
at (x_W, z_W) on the wall (m, the wall's plane y_W = its own). Kinds: "circle" (a dark
dot), "ring" (one dark ring on a white sticker), "rings2" (two concentric dark rings on a
sticker, in the target's own proportions: its outer two rings), "washer" (a steel annulus,
1.5 mm thick), "screw" (a screw head with its slot), "page" (a page of printed text,
`radius_m` its half-width). Units: m.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from pegbot.models.print_mesh import print_mesh

ITEM_KINDS = ("circle", "ring", "rings2", "washer", "screw", "page")
SURFACES = ("board", "wall")
LAYER_M = 2e-4  # an item's print in front of its surface (m): clear of the target's layers
WALL_SIZE_M = (5.0, 1.2)  # along x_W, up from the floor
WALL_RGBA = (0.78, 0.76, 0.70, 1.0)
DESK_RGBA = (0.62, 0.47, 0.33, 1.0)
GRAIN_RGBA = (0.45, 0.32, 0.21, 1.0)
DARK_RGBA = (0.06, 0.06, 0.06, 1.0)
PAPER_RGBA = (0.95, 0.95, 0.92, 1.0)
STEEL_RGBA = (0.55, 0.56, 0.58, 1.0)
PAGE_PX_PER_M = 1000.0  # the page's text printed on a 1 mm grid
DESK_PX_PER_M = 50.0  # the desk's grain on a 2 cm grid
PAGE_ASPECT = math.sqrt(2.0)  # ISO paper: height over width
WASHER_THICKNESS_M = 0.0015


@dataclass(frozen=True)
class ClutterItem:
    """One thing on the board or the wall (see the module's docstring): kind, surface,
    position (m, the surface's own two coordinates), outer radius (m; a page's half-width)
    and the seed of a page's text."""

    kind: str
    surface: str = "board"
    position_m: tuple[float, float] = (0.05, 0.05)
    radius_m: float = 0.006
    seed: int = 0

    def __post_init__(self):
        if self.kind not in ITEM_KINDS:
            raise ValueError(f"clutter kind {self.kind!r}: one of {', '.join(ITEM_KINDS)}")
        if self.surface not in SURFACES:
            raise ValueError(f"clutter surface {self.surface!r}: one of {', '.join(SURFACES)}")
        if not 0.001 <= self.radius_m <= 0.3:
            raise ValueError(f"clutter radius {self.radius_m:g} m: within 0.001-0.3 m (mm given?)")

    def to_json(self) -> dict:
        return {
            "kind": self.kind,
            "surface": self.surface,
            "position_m": list(self.position_m),
            "radius_m": self.radius_m,
            "seed": self.seed,
        }


def classroom_clutter() -> tuple[ClutterItem, ...]:
    """A classroom's: the board screwed down at two corners, a washer left on it; on the
    wall a page of notes and a round sticker."""
    return (
        ClutterItem("screw", "board", (0.065, 0.065), 0.004),
        ClutterItem("screw", "board", (-0.065, -0.065), 0.004),
        ClutterItem("washer", "board", (-0.05, 0.055), 0.008),
        ClutterItem("page", "wall", (0.55, 0.45), 0.074, seed=1),
        ClutterItem("ring", "wall", (1.1, 0.3), 0.03),
    )


@dataclass(frozen=True)
class Clutter:
    """The clutter (ClutterItem tuple), the wall (`wall_gap_m` behind the board's face,
    m; none when `wall` is false) and the desk's grain. The default is the kind world's:
    nothing; `classroom()` a room's."""

    items: tuple[ClutterItem, ...] = ()
    wall: bool = False
    wall_gap_m: float = 0.3
    desk_grain: bool = False

    @classmethod
    def classroom(cls) -> Clutter:
        """`classroom_clutter`, the wall 0.3 m behind the board, a wooden desk."""
        return cls(classroom_clutter(), True, 0.3, True)

    def __post_init__(self):
        if self.wall_gap_m < 0.05:
            raise ValueError(
                f"wall_gap_m {self.wall_gap_m:g} m: the wall stands at least 0.05 m behind the board"
            )

    def to_json(self) -> dict:
        return {
            "items": [i.to_json() for i in self.items],
            "wall": self.wall,
            "wall_gap_m": self.wall_gap_m,
            "desk_grain": self.desk_grain,
        }


def _free(p: np.ndarray, r: float, taken: list[tuple[np.ndarray, float]], gap: float) -> bool:
    return all(np.hypot(*(p - q)) >= r + s + gap for q, s in taken)


def draw_clutter(
    rng: np.random.Generator, board_half_m: float, keep_clear_m: float, x_board_m: float
) -> Clutter:
    """A sweep's clutter: 0-4 things on the board (beyond `keep_clear_m` of the hole, m,
    within the board's half-size `board_half_m`), 0-5 on the wall (a page one time in two),
    the wall 0.1-0.6 m behind the board's face."""
    items: list[ClutterItem] = []
    taken: list[tuple[np.ndarray, float]] = [(np.zeros(2), keep_clear_m)]
    for _ in range(int(rng.integers(0, 5))):
        kind = str(rng.choice(["circle", "ring", "rings2", "washer", "screw"]))
        r = float(rng.uniform(0.003, 0.006)) if kind == "screw" else float(rng.uniform(0.005, 0.012))
        for _ in range(20):  # a free place, if there is one
            p = rng.uniform(-1, 1, 2) * (board_half_m - r - 0.002)
            if _free(p, r, taken, 0.002):
                taken.append((p, r))
                items.append(ClutterItem(kind, "board", (float(p[0]), float(p[1])), r))
                break
    wall: list[tuple[np.ndarray, float]] = []
    if rng.uniform() < 0.5:
        p = np.array([x_board_m + rng.uniform(-0.5, 0.5), rng.uniform(0.15, 0.6)])
        wall.append((p, 0.11))
        items.append(
            ClutterItem("page", "wall", (float(p[0]), float(p[1])), 0.074, int(rng.integers(1 << 16)))
        )
    for _ in range(int(rng.integers(0, 5))):
        kind = str(rng.choice(["circle", "ring", "rings2", "washer"]))
        r = float(rng.uniform(0.01, 0.05))
        for _ in range(20):
            p = np.array([x_board_m + rng.uniform(-0.8, 0.8), rng.uniform(r + 0.01, 0.7)])
            if _free(p, r, wall, 0.005):
                wall.append((p, r))
                items.append(ClutterItem(kind, "wall", (float(p[0]), float(p[1])), r))
                break
    return Clutter(tuple(items), True, float(rng.uniform(0.1, 0.6)), True)


def page_image(seed: int, width_px: int) -> np.ndarray:
    """A page of text (grey, 0 = ink) `width_px` wide, ISO's proportions: random words in
    lines under a heading, the margins 8% of the width."""
    rng = np.random.default_rng(seed)
    h = int(round(width_px * PAGE_ASPECT))
    img = np.full((h, width_px), 255, np.uint8)
    m = int(0.08 * width_px)
    letters = np.array(list("abcdefghijklmnopqrstuvwxyz"))
    line_px = max(6, width_px // 28)
    scale = line_px / 40.0
    y = m + 2 * line_px
    cv2.putText(img, "Notes", (m, y), cv2.FONT_HERSHEY_SIMPLEX, 2 * scale, 0, 2, cv2.LINE_8)
    y += 2 * line_px
    while y < h - m:
        x, words = m, []
        while True:
            word = "".join(rng.choice(letters, int(rng.integers(2, 9))))
            (tw, _), _ = cv2.getTextSize(" ".join([*words, word]), cv2.FONT_HERSHEY_SIMPLEX, scale, 1)
            if m + tw > width_px - m:
                break
            words.append(word)
        cv2.putText(img, " ".join(words), (x, y), cv2.FONT_HERSHEY_SIMPLEX, scale, 0, 1, cv2.LINE_8)
        y += line_px
    return np.where(img < 128, 0, 255).astype(np.uint8)


def grain_image(size_m: tuple[float, float], seed: int = 7) -> np.ndarray:
    """A desk's grain (grey, 0 = the darker wood): bands along x wavering slowly."""
    rng = np.random.default_rng(seed)
    w, h = (int(round(s * DESK_PX_PER_M)) for s in size_m)
    x = np.arange(w)[None, :] / DESK_PX_PER_M
    y = np.arange(h)[:, None] / DESK_PX_PER_M
    phase = 2 * np.pi * rng.uniform(size=4)
    waver = 0.03 * np.sin(2 * np.pi * x / 1.7 + phase[0]) + 0.015 * np.sin(2 * np.pi * x / 0.6 + phase[1])
    bands = np.sin(2 * np.pi * (y + waver) / 0.09 + phase[2])
    return np.where(bands > 0.55, 0, 255).astype(np.uint8)


def _discs(item: ClutterItem, surface_rgba) -> list[tuple[float, float, tuple]]:
    """The item's layers, back to front: (radius m, thickness m, rgba)."""
    r = item.radius_m
    if item.kind == "circle":
        return [(r, LAYER_M / 2, DARK_RGBA)]
    if item.kind == "ring":
        return [
            (r, LAYER_M / 4, PAPER_RGBA),
            (0.85 * r, LAYER_M / 4, DARK_RGBA),
            (0.6 * r, LAYER_M / 4, PAPER_RGBA),
        ]
    if item.kind == "rings2":  # the target's outer two rings (17, 23 mm; 3 mm wide), scaled to r
        k = r / 0.0275
        layers = [(r, PAPER_RGBA), (0.0245 * k, DARK_RGBA), (0.0215 * k, PAPER_RGBA)]
        layers += [(0.0185 * k, DARK_RGBA), (0.0155 * k, PAPER_RGBA)]
        return [(radius, LAYER_M / 6, rgba) for radius, rgba in layers]
    if item.kind == "washer":
        return [(r, WASHER_THICKNESS_M, STEEL_RGBA), (0.45 * r, LAYER_M / 4, surface_rgba)]
    if item.kind == "screw":
        return [(r, 0.002, (0.25, 0.25, 0.27, 1.0))]
    raise ValueError(item.kind)


def add_clutter(plant, clutter: Clutter, X_WH: np.ndarray, board_rgba, floor_top_m: float) -> None:
    """Register the clutter's visual geometry on the world body: the board's items in
    front of its face (the board's hole frame at X_WH, 4x4), the wall `wall_gap_m` behind
    the hole's mouth (facing +y_W), the wall's items on it, the desk's grain on the floor
    (6 x 3 m about the origin, its top at `floor_top_m`)."""
    from pydrake.geometry import Box, Cylinder, Mesh
    from pydrake.math import RigidTransform, RotationMatrix

    world = plant.world_body()
    p_WH = np.asarray(X_WH)[:3, 3]
    y_wall = float(p_WH[1]) - clutter.wall_gap_m
    # an item's frame S on the wall: x to the right as seen from the path (-x_W), y down
    # (-z_W), z into the wall (-y_W), as a print's (pegbot.models.print_mesh)
    R_WS = RotationMatrix(np.column_stack([[-1.0, 0, 0], [0, 0, -1.0], [0, -1.0, 0]]))
    X_WH_ = RigidTransform(np.asarray(X_WH))
    if clutter.wall:
        W, Hh = WALL_SIZE_M
        X = RigidTransform([float(p_WH[0]), y_wall - 0.01, Hh / 2])
        plant.RegisterVisualGeometry(world, X, Box(W, 0.02, Hh), "wall", np.array(WALL_RGBA))
    for n, item in enumerate(clutter.items):
        if item.surface == "wall" and not clutter.wall:
            continue
        if item.surface == "board":
            X_WS = X_WH_ @ RigidTransform([*item.position_m, 0.0])
            surface = board_rgba
        else:
            X_WS = RigidTransform(R_WS, [item.position_m[0], y_wall, item.position_m[1]])
            surface = WALL_RGBA
        if item.kind == "page":
            w = 2 * item.radius_m
            h = w * PAGE_ASPECT
            paper = Box(w, h, LAYER_M / 2)
            plant.RegisterVisualGeometry(
                world,
                X_WS @ RigidTransform([0, 0, -LAYER_M / 4]),
                paper,
                f"clutter_{n}_paper",
                np.array(PAPER_RGBA),
            )
            obj = print_mesh(page_image(item.seed, int(round(w * PAGE_PX_PER_M))), PAGE_PX_PER_M, "page")
            plant.RegisterVisualGeometry(
                world,
                X_WS @ RigidTransform([-w / 2, -h / 2, -LAYER_M * 0.75]),
                Mesh(str(obj)),
                f"clutter_{n}_text",
                np.array(DARK_RGBA),
            )
            continue
        z = 0.0
        for k, (radius, thick, rgba) in enumerate(_discs(item, surface)):
            X = X_WS @ RigidTransform([0, 0, -(z + thick / 2)])
            plant.RegisterVisualGeometry(
                world, X, Cylinder(radius, thick), f"clutter_{n}_{k}", np.array(rgba)
            )
            z += thick
        if item.kind == "screw":
            slot = Box(1.6 * item.radius_m, 0.25 * item.radius_m, LAYER_M)
            X = X_WS @ RigidTransform(RotationMatrix.MakeZRotation(0.7 * n), [0, 0, -(z + LAYER_M / 2)])
            plant.RegisterVisualGeometry(world, X, slot, f"clutter_{n}_slot", np.array(DARK_RGBA))
    if clutter.desk_grain:
        size = (6.0, 3.0)
        obj = print_mesh(grain_image(size), DESK_PX_PER_M, "desk")
        # the grain a hair above the floor's top, facing up (the print faces -z: turned over)
        X = RigidTransform(
            RotationMatrix.MakeXRotation(math.pi), [-size[0] / 2, size[1] / 2, floor_top_m + 1e-4]
        )
        plant.RegisterVisualGeometry(world, X, Mesh(str(obj)), "desk_grain", np.array(GRAIN_RGBA))


__all__ = [
    "ITEM_KINDS",
    "SURFACES",
    "Clutter",
    "ClutterItem",
    "add_clutter",
    "classroom_clutter",
    "draw_clutter",
    "grain_image",
    "page_image",
]
