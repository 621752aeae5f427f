"""The target board: its geometry (from `board.toml`) and its Drake bodies.

Frame H: origin at the centre of the hole's mouth, z_H along the hole's axis into the
board, x_H horizontal. The hole is round, as drilled: for collision its wall is a regular
HOLE_SIDES-gon of boxes whose inscribed circle is the hole (a peg touches it at most
`hole_wall_excess_m` beyond the hole's own clearance: 0.01 mm for the packaged board), set
in a plate of four boxes, with a bottom plate behind it; the rings are visual-only discs
layered on the face. The judge's round clearance and this wall are the same hole.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
from pydrake.geometry import Box, Cylinder
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex, SpatialInertia, UnitInertia

from pegbot.models.params import DATA_DIR
from pegbot.models.printing import PrintSpec
from pegbot.models.toml_table import Table, read_toml

DEFAULT_BOARD_FILE = DATA_DIR / "board.toml"
RING_LAYER_M = 5e-5  # spacing of the printed layers in front of the face (m)
HOLE_SIDES = 32  # the round hole's wall, as a regular polygon of boxes
BOARD_RGBA = (0.95, 0.95, 0.92, 1.0)  # the plate's white
HOLE_WALL_M = 0.003  # radial thickness of the wall's boxes beyond the plate's square opening


@dataclass(frozen=True)
class BoardSpec:
    """Board size (m), hole radius and depth (m), printed rings: centre radii and width (m)."""

    width_m: float
    height_m: float
    thickness_m: float
    hole_radius_m: float
    hole_depth_m: float
    ring_centre_radii_m: tuple[float, ...]
    ring_width_m: float

    def printed_at(self, scale: float) -> BoardSpec:
        """The board with its rings as a printer that scales pages by `scale` put them on
        paper (the hole is drilled: unscaled)."""
        return replace(
            self,
            ring_centre_radii_m=tuple(r * scale for r in self.ring_centre_radii_m),
            ring_width_m=self.ring_width_m * scale,
        )

    def to_toml(self, note: str = "") -> str:
        """This board as a board.toml (m) that `load_board` reads, `note` a comment."""
        head = "".join(f"# {line}\n" for line in note.splitlines())
        radii = ", ".join(repr(r) for r in self.ring_centre_radii_m)
        return (
            f"{head}[board]\nwidth_m = {self.width_m!r}\nheight_m = {self.height_m!r}\n"
            f"thickness_m = {self.thickness_m!r}\nhole_radius_m = {self.hole_radius_m!r}\n"
            f"hole_depth_m = {self.hole_depth_m!r}\n\n[rings]\ncentre_radii_m = [{radii}]\n"
            f"width_m = {self.ring_width_m!r}\n"
        )

    def clearance_m(self, peg_radius_m: float) -> float:
        """Radial clearance (m) between the hole and a peg."""
        return self.hole_radius_m - peg_radius_m

    def hole_wall_excess_m(self, peg_radius_m: float) -> float:
        """How much further (m) than the clearance a peg's axis may stray from the hole's
        before the polygonal wall stops it: the polygon's corners lie beyond the circle."""
        return self.clearance_m(peg_radius_m) * (1.0 / np.cos(np.pi / HOLE_SIDES) - 1.0)


def load_board(path: Path | str | None = None) -> BoardSpec:
    """Read a board file (default: the packaged `board.toml`)."""
    path = Path(path) if path is not None else DEFAULT_BOARD_FILE
    root = Table(read_toml(path), path)
    b = root.table("board")
    r = root.table("rings")
    spec = BoardSpec(
        width_m=b.float("width_m", positive=True),
        height_m=b.float("height_m", positive=True),
        thickness_m=b.float("thickness_m", positive=True),
        hole_radius_m=b.float("hole_radius_m", positive=True),
        hole_depth_m=b.float("hole_depth_m", positive=True),
        ring_centre_radii_m=r.floats("centre_radii_m", 3),
        ring_width_m=r.float("width_m", positive=True),
    )
    b.finish()
    r.finish()
    root.finish()
    if spec.hole_depth_m > spec.thickness_m:
        raise b.error("hole_depth_m", f"must not exceed thickness_m ({spec.thickness_m})")
    radii = spec.ring_centre_radii_m
    if list(radii) != sorted(radii) or radii[0] - spec.ring_width_m / 2 <= spec.hole_radius_m:
        raise r.error("centre_radii_m", "must increase and leave the hole clear")
    if radii[-1] + spec.ring_width_m / 2 >= min(spec.width_m, spec.height_m) / 2:
        raise r.error("centre_radii_m", "the outer ring must fit on the board")
    return spec


def add_board(
    plant: MultibodyPlant,
    spec: BoardSpec,
    X_PH: RigidTransform,
    parent_frame=None,
    name: str = "board",
    weld: bool = True,
    printed: PrintSpec | None = None,
) -> ModelInstanceIndex:
    """Weld a board to `parent_frame` (default: world) with its hole frame H at X_PH; with
    `weld=False` the board is a free body, to be placed in the context. Its rings as
    `printed` (default: to size and flat)."""
    printed = printed or PrintSpec()
    instance = plant.AddModelInstance(name)
    body = plant.AddRigidBody(
        "board", instance, SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidBox(0.16, 0.16, 0.03))
    )
    if weld:
        frame = parent_frame if parent_frame is not None else plant.world_frame()
        plant.WeldFrames(frame, body.body_frame(), X_PH)
    friction = CoulombFriction(0.5, 0.5)
    white = np.array(BOARD_RGBA)
    dark = np.array([0.05, 0.05, 0.05, 1.0])
    r_h, t = spec.hole_radius_m, spec.thickness_m
    W, H = spec.width_m, spec.height_m
    # printed rings: alternating dark and white discs, largest first, just in front of the face
    layers = []
    k_print = printed.scale
    for rc in sorted(spec.ring_centre_radii_m, reverse=True):
        layers += [
            (k_print * (rc + spec.ring_width_m / 2), dark),
            (k_print * (rc - spec.ring_width_m / 2), white),
        ]
    layers.append((r_h, dark))
    X_HP = printed.X_HP(layers[0][0])
    for k, (radius, colour) in reversed(list(enumerate(layers))):
        z = -(k + 1) * RING_LAYER_M
        plant.RegisterVisualGeometry(
            body,
            X_HP @ RigidTransform([0, 0, z + RING_LAYER_M / 4]),
            Cylinder(radius, RING_LAYER_M / 2),
            f"print_{k}",
            colour,
        )
    # the plate: four boxes around a square opening of half-side `a`, which the hole's wall
    # of HOLE_SIDES boxes (tangent to the hole's circle) fills up to the circle
    a = r_h + HOLE_WALL_M
    side_w = (W - 2 * a) / 2
    side_h = (H - 2 * a) / 2
    pieces = [
        ("left", Box(side_w, H, t), np.array([-(a + side_w / 2), 0, t / 2]), None),
        ("right", Box(side_w, H, t), np.array([a + side_w / 2, 0, t / 2]), None),
        ("top", Box(2 * a, side_h, t), np.array([0, -(a + side_h / 2), t / 2]), None),
        ("bottom", Box(2 * a, side_h, t), np.array([0, a + side_h / 2, t / 2]), None),
    ]
    radial = a * np.sqrt(2.0) - r_h + 1e-4  # out past the opening's corners
    tangential = 2.0 * (r_h + radial) * np.tan(np.pi / HOLE_SIDES)
    for k in range(HOLE_SIDES):
        angle = 2.0 * np.pi * k / HOLE_SIDES
        centre = (r_h + radial / 2) * np.array([np.cos(angle), np.sin(angle), 0.0]) + [0, 0, t / 2]
        pieces.append(
            (f"wall_{k:02d}", Box(radial, tangential, t), centre, RotationMatrix.MakeZRotation(angle))
        )
    back = t - spec.hole_depth_m
    if back > 1e-6:
        end = Box(2 * a, 2 * a, back)
        pieces.append(("hole_end", end, np.array([0, 0, spec.hole_depth_m + back / 2]), None))
    for label, shape, p, R in pieces:
        X = RigidTransform(p) if R is None else RigidTransform(R, p)
        plant.RegisterCollisionGeometry(body, X, shape, f"{label}_collision", friction)
        plant.RegisterVisualGeometry(body, X, shape, f"{label}_visual", white)
    return instance
