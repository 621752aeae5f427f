"""A builder's URDF checked as Drake will load it, when the robot is loaded: every mesh it
names resolves to a file, and every link's mass (kg) and inertia (kg m^2) is a figure of a
small robot. So `pegbot model`, `plan` and `sim` accept or refuse the same files, with one
`ModelFileError` naming the link and the fix."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

from pegbot.models.exceptions import ModelFileError

# a link of a robot this size weighs less than this (kg): more is a unit mistake (grams?)
MAX_LINK_MASS_KG = 50.0
# a principal moment of such a link is below this (kg m^2): 50 kg at 1 m
MAX_INERTIA_KG_M2 = 50.0
INERTIA_KEYS = ("ixx", "iyy", "izz", "ixy", "ixz", "iyz")


def _number(urdf: Path, where: str, text: str | None) -> float:
    try:
        v = float(text if text is not None else "nan")
    except ValueError:
        v = math.nan
    if not math.isfinite(v):
        raise ModelFileError(urdf, f"{where}: not a finite number: {text!r}")
    return v


def mesh_path(urdf: Path, filename: str, link: str) -> Path:
    """The file a `<mesh filename=...>` of `link` names, resolved as Drake resolves it for a
    URDF loaded without packages: relative to the URDF's folder, or absolute (file:// too)."""
    if filename.startswith("package://"):
        raise ModelFileError(
            urdf,
            f"link '{link}': mesh {filename!r}: pegbot loads URDFs without ROS packages; write the "
            "mesh's path relative to the URDF's folder (e.g. meshes/part.stl) or absolute",
        )
    name = filename[len("file://") :] if filename.startswith("file://") else filename
    path = Path(name)
    if not path.is_absolute():
        path = urdf.parent / path
    if not path.is_file():
        raise ModelFileError(
            urdf, f"link '{link}': mesh {filename!r}: no such file ({path}); fix the path or add the file"
        )
    return path


def check_urdf_files(urdf: Path) -> None:
    """ModelFileError unless every mesh `urdf` names is a file and every inertial is a small
    robot's: mass in [0, MAX_LINK_MASS_KG] kg, moments finite, at most MAX_INERTIA_KG_M2."""
    urdf = Path(urdf)
    try:
        root = ET.parse(urdf).getroot()
    except (OSError, ET.ParseError) as e:
        raise ModelFileError(urdf, f"cannot parse URDF: {e}") from None
    for link in root.iter("link"):
        name = link.get("name", "?")
        for mesh in link.iter("mesh"):
            mesh_path(urdf, mesh.get("filename", ""), name)
        inertial = link.find("inertial")
        if inertial is None:
            continue
        mass = inertial.find("mass")
        if mass is not None:
            m = _number(urdf, f"link '{name}' mass", mass.get("value"))
            if not 0.0 <= m <= MAX_LINK_MASS_KG:
                raise ModelFileError(
                    urdf,
                    f"link '{name}' mass {m:g} kg: a link of this robot weighs 0 to "
                    f"{MAX_LINK_MASS_KG:g} kg (kg, not grams?)",
                )
        inertia = inertial.find("inertia")
        if inertia is not None:
            for key in INERTIA_KEYS:
                v = _number(urdf, f"link '{name}' inertia {key}", inertia.get(key, "0"))
                if abs(v) > MAX_INERTIA_KG_M2 or (key in INERTIA_KEYS[:3] and v < 0.0):
                    raise ModelFileError(
                        urdf,
                        f"link '{name}' inertia {key} = {v:g} kg m^2: a moment of this robot's links lies "
                        f"in [0, {MAX_INERTIA_KG_M2:g}] kg m^2 (kg m^2, not g mm^2?)",
                    )


__all__ = ["MAX_INERTIA_KG_M2", "MAX_LINK_MASS_KG", "check_urdf_files", "mesh_path"]
