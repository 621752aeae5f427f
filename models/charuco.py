"""The calibration board: a ChArUco board (a chessboard whose white squares hold ArUco
markers, OpenCV's `cv2.aruco.CharucoBoard`), its printable image and its Drake bodies.

Frame K is OpenCV's board frame: origin at the chessboard's outer top-left corner, x_K
along the rows (to the right as printed), y_K down the columns, z_K into the board. In a
simulated world the board stands where the scenario's hole would be: its centre at the
hole frame H's origin, x_K = -x_H, y_K = -y_H (H's y is up), z_K = z_H.
"""

from __future__ import annotations

import hashlib
from dataclasses import asdict, dataclass, replace
from pathlib import Path

import cv2
import numpy as np

from pegbot.models.params import DATA_DIR
from pegbot.models.print_mesh import black_rectangles, print_mesh
from pegbot.models.toml_table import Table, read_toml

DEFAULT_CHARUCO_FILE = DATA_DIR / "charuco.toml"
PRINT_PX_PER_M = 8000.0  # the simulated print: its edges on a grid of 8 cells per mm


@dataclass(frozen=True)
class CharucoSpec:
    """Squares along x and y, square and marker sides (m), the ArUco dictionary's name,
    and the plate's thickness (m)."""

    squares_x: int = 8
    squares_y: int = 6
    square_m: float = 0.02
    marker_m: float = 0.015
    dictionary: str = "DICT_4X4_50"
    thickness_m: float = 0.005

    @property
    def size_m(self) -> tuple[float, float]:
        """(width, height) of the chessboard (m)."""
        return self.squares_x * self.square_m, self.squares_y * self.square_m

    def cv_board(self) -> cv2.aruco.CharucoBoard:
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, self.dictionary))
        return cv2.aruco.CharucoBoard((self.squares_x, self.squares_y), self.square_m, self.marker_m, d)

    def corners_K(self) -> np.ndarray:
        """The inner chessboard corners (N, 3) in K (m), indexed by OpenCV's corner id."""
        return np.asarray(self.cv_board().getChessboardCorners(), dtype=float).reshape(-1, 3)

    def printed_at(self, scale: float) -> CharucoSpec:
        """The board as a printer that scales pages by `scale` (printed over file size)
        puts it on paper: squares and markers `scale` times their sides."""
        return replace(self, square_m=self.square_m * scale, marker_m=self.marker_m * scale)

    def to_toml(self, note: str = "") -> str:
        """This board as a charuco.toml (m) that `load_charuco` reads, `note` a comment."""
        head = "".join(f"# {line}\n" for line in note.splitlines())
        return (
            f"{head}[charuco]\nsquares_x = {self.squares_x}\nsquares_y = {self.squares_y}\n"
            f"square_m = {self.square_m!r}\nmarker_m = {self.marker_m!r}\n"
            f'dictionary = "{self.dictionary}"\nthickness_m = {self.thickness_m!r}\n'
        )

    def image(self, px_per_m: float = PRINT_PX_PER_M, margin_m: float = 0.0) -> np.ndarray:
        """The board as a grey image (uint8) at `px_per_m`, with a white margin (m)."""
        w, h = self.size_m
        m = int(round(margin_m * px_per_m))
        size = (int(round(w * px_per_m)) + 2 * m, int(round(h * px_per_m)) + 2 * m)
        return self.cv_board().generateImage(size, marginSize=m)


def load_charuco(path: Path | str | None = None) -> CharucoSpec:
    """Read a ChArUco board file (default: the packaged `charuco.toml`)."""
    path = Path(path) if path is not None else DEFAULT_CHARUCO_FILE
    root = Table(read_toml(path), path)
    t = root.table("charuco")
    d = CharucoSpec()
    spec = CharucoSpec(
        squares_x=t.int("squares_x", d.squares_x),
        squares_y=t.int("squares_y", d.squares_y),
        square_m=t.float("square_m", d.square_m, positive=True),
        marker_m=t.float("marker_m", d.marker_m, positive=True),
        dictionary=t.str("dictionary", d.dictionary),
        thickness_m=t.float("thickness_m", d.thickness_m, positive=True),
    )
    t.finish()
    root.finish()
    if spec.marker_m >= spec.square_m:
        raise t.error("marker_m", f"must be smaller than square_m ({spec.square_m} m)")
    if not hasattr(cv2.aruco, spec.dictionary) or not spec.dictionary.startswith("DICT_"):
        raise t.error("dictionary", f"not an OpenCV ArUco dictionary: {spec.dictionary!r}")
    if min(spec.squares_x, spec.squares_y) < 3:
        raise t.error("squares_x", "need at least 3 x 3 squares")
    return spec


def X_HK(spec: CharucoSpec) -> np.ndarray:
    """Pose (4x4) of the board frame K in a hole frame H: the board centred on H's origin."""
    w, h = spec.size_m
    X = np.diag([-1.0, -1.0, 1.0, 1.0])
    X[:3, 3] = [w / 2, h / 2, 0.0]
    return X


def board_mesh(spec: CharucoSpec) -> Path:
    """The board's print as geometry (OBJ, in the user's cache, keyed by the spec): its black
    squares and marker cells as rectangles (`black_rectangles` of the image at
    PRINT_PX_PER_M, exact where the print's edges fall on that grid), vertices in K (m),
    facing -z_K. Geometry, not a texture: every render engine draws it alike (Drake's
    RenderEngineGl draws no OBJ texture here) and its edges stay sharp at any distance."""
    key = hashlib.sha1(repr(sorted(asdict(spec).items())).encode()).hexdigest()[:12]
    return print_mesh(spec.image(), PRINT_PX_PER_M, f"charuco-{key}")


def add_charuco(plant, spec: CharucoSpec, X_WK, name: str = "charuco") -> None:
    """Weld the board to the world with its frame K at X_WK (RigidTransform): a white plate
    behind the face (collision and visual) and the printed face."""
    from pydrake.geometry import Box, Mesh
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import CoulombFriction

    model = plant.AddModelInstance(name)
    w, h = spec.size_m
    margin = 0.01
    plate = Box(w + 2 * margin, h + 2 * margin, spec.thickness_m)
    X_KP = RigidTransform([w / 2, h / 2, spec.thickness_m / 2 + 1e-4])
    from pydrake.multibody.tree import SpatialInertia, UnitInertia

    body = plant.AddRigidBody(
        "charuco", model, SpatialInertia(0.2, np.zeros(3), UnitInertia.SolidBox(w, h, 0.005))
    )
    plant.WeldFrames(plant.world_frame(), body.body_frame(), X_WK)
    plant.RegisterCollisionGeometry(body, X_KP, plate, "plate_collision", CoulombFriction(0.5, 0.5))
    plant.RegisterVisualGeometry(body, X_KP, plate, "plate_visual", np.array([0.97, 0.97, 0.97, 1.0]))
    # the print's black over the white plate
    plant.RegisterVisualGeometry(
        body, RigidTransform(), Mesh(str(board_mesh(spec))), "face", np.array([0.02, 0.02, 0.02, 1.0])
    )


__all__ = ["CharucoSpec", "X_HK", "add_charuco", "black_rectangles", "board_mesh", "load_charuco"]
