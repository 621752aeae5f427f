"""The target board: its geometry (from `board.toml`) and its Drake bodies.

Frame H: origin at the centre of the hole's mouth, z_H along the hole's axis into the
board, x_H horizontal. The hole is modelled for collision as a square opening of side
2 * hole radius between four boxes (its inscribed circle is the round hole) with a
bottom plate behind it; the rings are visual-only discs layered on the face.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.geometry import Box, Cylinder
from pydrake.math import RigidTransform
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex, SpatialInertia, UnitInertia

from pegbot.models.params import DATA_DIR
from pegbot.models.toml_table import Table, read_toml

DEFAULT_BOARD_FILE = DATA_DIR / "board.toml"
RING_LAYER_M = 5e-5  # spacing of the printed layers in front of the face (m)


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

    def clearance_m(self, peg_radius_m: float) -> float:
        """Radial clearance (m) between the hole and a peg."""
        return self.hole_radius_m - peg_radius_m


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
) -> ModelInstanceIndex:
    """Weld a board to `parent_frame` (default: world) with its hole frame H at X_PH; with
    `weld=False` the board is a free body, to be placed in the context."""
    instance = plant.AddModelInstance(name)
    body = plant.AddRigidBody(
        "board", instance, SpatialInertia(1.0, np.zeros(3), UnitInertia.SolidBox(0.16, 0.16, 0.03))
    )
    if weld:
        frame = parent_frame if parent_frame is not None else plant.world_frame()
        plant.WeldFrames(frame, body.body_frame(), X_PH)
    friction = CoulombFriction(0.5, 0.5)
    white = np.array([0.95, 0.95, 0.92, 1.0])
    dark = np.array([0.05, 0.05, 0.05, 1.0])
    r_h, t = spec.hole_radius_m, spec.thickness_m
    W, H = spec.width_m, spec.height_m
    # printed rings: alternating dark and white discs, largest first, just in front of the face
    layers = []
    for rc in sorted(spec.ring_centre_radii_m, reverse=True):
        layers += [(rc + spec.ring_width_m / 2, dark), (rc - spec.ring_width_m / 2, white)]
    layers.append((r_h, dark))
    for k, (radius, colour) in reversed(list(enumerate(layers))):
        z = -(k + 1) * RING_LAYER_M
        plant.RegisterVisualGeometry(
            body,
            RigidTransform([0, 0, z + RING_LAYER_M / 4]),
            Cylinder(radius, RING_LAYER_M / 2),
            f"print_{k}",
            colour,
        )
    # four boxes around the square opening, then the bottom of the blind hole
    side_w = (W - 2 * r_h) / 2
    side_h = (H - 2 * r_h) / 2
    pieces = [
        ("left", Box(side_w, H, t), [-(r_h + side_w / 2), 0, t / 2]),
        ("right", Box(side_w, H, t), [r_h + side_w / 2, 0, t / 2]),
        ("top", Box(2 * r_h, side_h, t), [0, -(r_h + side_h / 2), t / 2]),
        ("bottom", Box(2 * r_h, side_h, t), [0, r_h + side_h / 2, t / 2]),
    ]
    back = t - spec.hole_depth_m
    if back > 1e-6:
        pieces.append(("hole_end", Box(2 * r_h, 2 * r_h, back), [0, 0, spec.hole_depth_m + back / 2]))
    for label, shape, p in pieces:
        X = RigidTransform(p)
        plant.RegisterCollisionGeometry(body, X, shape, f"{label}_collision", friction)
        plant.RegisterVisualGeometry(body, X, shape, f"{label}_visual", white)
    return instance
