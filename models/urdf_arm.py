"""The arm's DH table read from its URDF, the one source of the arm's geometry.

The chain from the base frame B through the four named joints to the tool frame E is read
from the joints' origins and axes at q = 0 and checked to be an arm the analytic IK
solves: a revolute yaw joint on B's z axis, then three revolute pitch joints whose axes
are parallel (within AXIS_TOL_RAD), perpendicular to the yaw axis and along -y of B at
q = 0 (a positive angle lifts the arm), with the shoulder axis crossing the yaw axis or
straight ahead of it (a_1, the SO-101's 30 mm), the links straight ahead along x of B at
q = 0 and E oriented as DH frame 4. Joints the task holds still (a wrist roll about the
peg's axis, a gripper's jaw: `held`, each at its angle) count as fixed. Anything else is a
`ModelFileError` naming the joint and what is wrong. Lengths in m, angles in rad.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from pegbot.models.exceptions import ModelFileError

AXIS_TOL_RAD = 1e-6  # pitch axes parallel, and perpendicular to the yaw axis, within this
LENGTH_TOL_M = 1e-6  # offsets the analytic IK has no term for must be below this


def _rpy(rpy) -> np.ndarray:
    """URDF's rpy (fixed axes x, y, z) as a rotation matrix."""
    r, p, y = rpy
    cr, sr, cp, sp, cy, sy = math.cos(r), math.sin(r), math.cos(p), math.sin(p), math.cos(y), math.sin(y)
    Rx = np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    Ry = np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
    Rz = np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
    return Rz @ Ry @ Rx


def _floats(text: str | None, n: int, default: str, urdf: Path, where: str) -> np.ndarray:
    try:
        v = np.array([float(x) for x in (text or default).split()])
    except ValueError:
        raise ModelFileError(urdf, f"{where}: not {n} numbers: {text!r}") from None
    if v.shape != (n,) or not np.all(np.isfinite(v)):
        raise ModelFileError(urdf, f"{where}: not {n} finite numbers: {text!r}")
    return v


@dataclass(frozen=True)
class UrdfJoint:
    """One URDF joint: its type, links, origin X_PJ (4x4, parent link to joint frame) and axis."""

    name: str
    type: str
    parent: str
    child: str
    X_PJ: np.ndarray
    axis: np.ndarray


def read_joints(urdf: Path) -> dict[str, UrdfJoint]:
    """Every joint of the URDF by its child link."""
    try:
        root = ET.parse(urdf).getroot()
    except (OSError, ET.ParseError) as e:
        raise ModelFileError(urdf, f"cannot parse URDF: {e}") from None
    return joints_of(root, urdf)


def joints_of(root: ET.Element, urdf: Path) -> dict[str, UrdfJoint]:
    """Every joint of a parsed URDF (`urdf` names it in errors) by its child link."""
    by_child = {}
    for j in root.findall("joint"):
        name = j.get("name", "?")
        parent, child, origin, axis = (j.find(t) for t in ("parent", "child", "origin", "axis"))
        if parent is None or child is None:
            raise ModelFileError(urdf, f"joint '{name}' has no parent or child link")
        X = np.eye(4)
        if origin is not None:
            X[:3, :3] = _rpy(_floats(origin.get("rpy"), 3, "0 0 0", urdf, f"joint '{name}' origin rpy"))
            X[:3, 3] = _floats(origin.get("xyz"), 3, "0 0 0", urdf, f"joint '{name}' origin xyz")
        a = _floats(None if axis is None else axis.get("xyz"), 3, "1 0 0", urdf, f"joint '{name}' axis")
        kind = j.get("type", "?")
        if np.linalg.norm(a) < 1e-12:
            if kind != "fixed":  # a fixed joint's axis means nothing (exporters write 0 0 0)
                raise ModelFileError(urdf, f"joint '{name}': its axis is zero")
            a = np.array([1.0, 0.0, 0.0])
        by_child[child.get("link")] = UrdfJoint(
            name, kind, parent.get("link"), child.get("link"), X, a / np.linalg.norm(a)
        )
    return by_child


def chain(
    urdf: Path, base: str, joint_names: tuple[str, ...], tool: str, held: dict[str, float] | None = None
) -> list[tuple[UrdfJoint, np.ndarray]]:
    """The joints from link `base` to link `tool`, each with its frame's pose X_BJ at q = 0,
    a joint of `held` (name: angle, rad) made fixed at its angle; ModelFileError unless the
    movable ones left are exactly `joint_names`, revolute, in order."""
    joints = {
        child: (_held_fixed(j, held[j.name], urdf) if held and j.name in held else j)
        for child, j in read_joints(urdf).items()
    }
    path = []
    link = tool
    while link != base:
        j = joints.get(link)
        if j is None:
            raise ModelFileError(
                urdf,
                f"no chain of joints from the base link '{base}' to the tool frame '{tool}' "
                f"(stuck at '{link}')",
            )
        path.append(j)
        link = j.parent
        if len(path) > len(joints):
            raise ModelFileError(urdf, f"the joints above '{tool}' form a loop")
    path.reverse()
    movable = [j for j in path if j.type != "fixed"]
    names = tuple(j.name for j in movable)
    for j in movable:
        if j.name not in joint_names:
            raise ModelFileError(
                urdf,
                f"joint '{j.name}' ({j.type}) lies between '{base}' and '{tool}' but is not one of "
                f"the arm's joints {list(joint_names)}",
            )
        if j.type not in ("revolute", "continuous"):
            raise ModelFileError(urdf, f"joint '{j.name}' is {j.type}; the arm's joints must be revolute")
    if names != tuple(joint_names):
        raise ModelFileError(
            urdf,
            f"the joints from '{base}' to '{tool}' are {list(names)}, not robot.toml's "
            f"{list(joint_names)} in order",
        )
    out, X = [], np.eye(4)
    for j in path:
        X = X @ j.X_PJ
        out.append((j, X.copy()))
    return out


def _held_fixed(j: UrdfJoint, angle: float, urdf: Path) -> UrdfJoint:
    """The joint `j` as a fixed one at `angle` (rad)."""
    if j.type not in ("revolute", "continuous"):
        raise ModelFileError(urdf, f"joint '{j.name}' is {j.type}; only a revolute joint can be held")
    X = j.X_PJ.copy()
    X[:3, :3] = X[:3, :3] @ _axis_rotation(j.axis, angle)
    return replace(j, type="fixed", X_PJ=X)


def _segment_length(links, joint: str, next_joint: str | None) -> float:
    """The length (m) from `joint`'s frame to the next joint's (or, for None, the tool
    frame's), from the URDF's own origins between them (no rounding through the chain)."""
    names = [j.name for j, _ in links]
    start = names.index(joint) + 1
    stop = names.index(next_joint) + 1 if next_joint is not None else len(links)
    rel = np.eye(4)
    for j, _ in links[start:stop]:
        rel = rel @ j.X_PJ
    t = rel[:3, 3]
    nonzero = np.flatnonzero(t)
    return float(abs(t[nonzero[0]])) if len(nonzero) == 1 else float(np.linalg.norm(t))


def dh_from_urdf(
    urdf: Path | str, base: str, joint_names: tuple[str, ...], tool: str, held: dict[str, float] | None = None
) -> dict:
    """The standard DH table (alpha, a, d: rad, m) of the arm in the URDF, checked to be a
    yaw-plus-three-pitch arm as the module's docstring says (`held`: as for `chain`)."""
    urdf = Path(urdf)
    links = chain(urdf, base, joint_names, tool, held)
    frames = {j.name: X for j, X in links if j.type != "fixed"}
    axes = {j.name: X[:3, :3] @ j.axis for j, X in links if j.type != "fixed"}
    X_BE = links[-1][1]
    yaw, *pitches = joint_names

    def fail(joint: str, why: str):
        raise ModelFileError(urdf, f"joint '{joint}': {why}")

    z = np.array([0.0, 0.0, 1.0])
    if np.linalg.norm(np.cross(axes[yaw], z)) > AXIS_TOL_RAD or axes[yaw] @ z < 0:
        fail(
            yaw,
            f"its axis at q = 0 is {np.round(axes[yaw], 6).tolist()} in '{base}'; the yaw axis must be +z",
        )
    if np.linalg.norm(frames[yaw][:2, 3]) > LENGTH_TOL_M:
        fail(yaw, f"it sits {frames[yaw][:2, 3].tolist()} m off the base frame's z axis")
    down_y = np.array([0.0, -1.0, 0.0])
    for name in pitches:
        a = axes[name]
        angle = math.acos(max(-1.0, min(1.0, float(a @ axes[pitches[0]]))))
        if name != pitches[0] and angle > AXIS_TOL_RAD:
            fail(name, f"its axis is {angle:.3g} rad from {pitches[0]}'s: the pitch axes must be parallel")
        if abs(a @ z) > AXIS_TOL_RAD:
            fail(name, f"its axis is not perpendicular to the yaw axis ({a @ z:.3g} along it)")
        if np.linalg.norm(a - down_y) > AXIS_TOL_RAD:
            fail(
                name,
                f"its axis at q = 0 is {np.round(a, 6).tolist()} in '{base}'; pegbot's model needs -y "
                "(the links straight ahead along +x, a positive angle lifting them)",
            )
    p = [frames[n][:3, 3] for n in pitches] + [X_BE[:3, 3]]
    shoulder = p[0]
    if abs(shoulder[1]) > LENGTH_TOL_M or shoulder[0] < -LENGTH_TOL_M:
        fail(
            pitches[0],
            f"its axis passes {shoulder[:2].tolist()} m from the yaw axis; it must cross it or lie "
            "straight ahead of it along +x",
        )
    a1 = float(shoulder[0]) if shoulder[0] > LENGTH_TOL_M else 0.0
    a_len = []
    for k in range(3):
        step = p[k + 1] - p[k]
        if abs(step[1]) > LENGTH_TOL_M or abs(step[2]) > LENGTH_TOL_M or step[0] <= 0:
            after = pitches[k + 1] if k < 2 else f"the tool frame '{tool}'"
            fail(
                pitches[k],
                f"at q = 0 the link to {after} is {step.tolist()} m; it must run straight ahead along +x "
                "(pegbot's DH table has no joint offsets: re-zero the joint in the URDF)",
            )
        a_len.append(_segment_length(links, pitches[k], pitches[k + 1] if k < 2 else None))
    R_want = _rpy((math.pi / 2, 0.0, 0.0))
    if np.abs(X_BE[:3, :3] - R_want).max() > AXIS_TOL_RAD:
        fail(
            pitches[-1],
            f"the tool frame '{tool}' is not oriented as DH frame 4 (x ahead, z along -y) at q = 0",
        )
    return {
        "alpha": (math.pi / 2, 0.0, 0.0, 0.0),
        "a": (a1, *a_len),
        "d": (float(shoulder[2]), 0.0, 0.0, 0.0),
    }


def _axis_rotation(axis: np.ndarray, angle: float) -> np.ndarray:
    """Rotation matrix of `angle` (rad) about the unit `axis`."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_rotvec(np.asarray(axis, dtype=float) * angle).as_matrix()


def joint_transforms(
    path: list[tuple[UrdfJoint, np.ndarray]], joint_names: tuple[str, ...], q: np.ndarray
) -> list[tuple[str, str, np.ndarray]]:
    """(parent link, child link, X_PC 4x4) of every joint of `chain()`'s path at the arm's
    angles `q` (rad, in `joint_names`' order; fixed joints as they are): the URDF's own
    link frames, as a tf tree or a viewer draws them."""
    angle = dict(zip(joint_names, np.asarray(q, dtype=float), strict=True))
    out = []
    for j, _ in path:
        X = j.X_PJ.copy()
        if j.type != "fixed":
            R = np.eye(4)
            R[:3, :3] = _axis_rotation(j.axis, angle[j.name])
            X = X @ R
        out.append((j.parent, j.child, X))
    return out


CAMERA_OPTICAL_FRAME = "camera_color_optical_frame"  # the frame's name in ROS's RealSense wrapper


def _rpy_of(R: np.ndarray) -> tuple[float, float, float]:
    """URDF's rpy (fixed axes x, y, z: R = Rz(y) Ry(p) Rx(r)) of a rotation matrix."""
    p = math.asin(float(np.clip(-R[2, 0], -1.0, 1.0)))
    if abs(R[2, 0]) < 1.0 - 1e-12:
        return math.atan2(R[2, 1], R[2, 2]), p, math.atan2(R[1, 0], R[0, 0])
    return 0.0, p, math.atan2(-R[0, 1], R[1, 1])  # gimbal lock: the roll folded into the yaw


def held_urdf(urdf: Path | str, held: dict[str, float]) -> str:
    """The URDF's text with each joint of `held` (name: angle, rad) made fixed at its angle
    (its origin turned about its axis) and relative mesh paths made absolute: what a plant
    is built from when the task holds those joints still."""
    urdf = Path(urdf)
    try:
        tree = ET.parse(urdf)
    except (OSError, ET.ParseError) as e:
        raise ModelFileError(urdf, f"cannot parse URDF: {e}") from None
    root = tree.getroot()
    by_child = joints_of(root, urdf)
    by_name = {j.name: j for j in by_child.values()}
    for element in root.findall("joint"):
        name = element.get("name")
        if name not in held:
            continue
        j = _held_fixed(by_name[name], held[name], urdf)
        element.set("type", "fixed")
        for tag in ("axis", "limit", "dynamics", "mimic", "safety_controller", "calibration"):
            for child in element.findall(tag):
                element.remove(child)
        origin = element.find("origin")
        if origin is None:
            origin = ET.SubElement(element, "origin")
        origin.set("xyz", " ".join(repr(float(v)) for v in j.X_PJ[:3, 3]))
        origin.set("rpy", " ".join(repr(float(v)) for v in _rpy_of(j.X_PJ[:3, :3])))
    for mesh in root.iter("mesh"):
        name = mesh.get("filename", "")
        if name and "://" not in name and not Path(name).is_absolute():
            mesh.set("filename", str((urdf.parent / name).resolve()))
    return ET.tostring(root, encoding="unicode")


def calibrated_urdf(params) -> str:
    """The arm's URDF as the calibration in force has it, for other tools: its joints'
    limits those in force (rad; narrowed to the servos' reach), and the camera's optical
    frame CAMERA_OPTICAL_FRAME on the tool link at the calibrated mount X_EC (m). The
    calibrated joint offsets live in the servos' zero angles, so a joint's angle here is the
    true one. Geometry and inertias are the URDF's."""
    urdf = Path(params.arm_urdf)
    try:
        tree = ET.parse(urdf)
    except (OSError, ET.ParseError) as e:
        raise ModelFileError(urdf, f"cannot parse URDF: {e}") from None
    root = tree.getroot()
    joints = {j.get("name"): j for j in root.findall("joint")}
    for k, name in enumerate(params.joint_names):
        limit = joints[name].find("limit")
        if limit is None:
            limit = ET.SubElement(joints[name], "limit")
        limit.set("lower", repr(float(params.limits.lower[k])))
        limit.set("upper", repr(float(params.limits.upper[k])))
    for j in list(root.findall("joint")):
        child = j.find("child")
        if child is not None and child.get("link") == CAMERA_OPTICAL_FRAME:
            root.remove(j)
    for link in list(root.iter("link")):
        if link.get("name") == CAMERA_OPTICAL_FRAME:
            root.remove(link)
    X = np.asarray(params.camera.X_EC, dtype=float)
    ET.SubElement(root, "link", name=CAMERA_OPTICAL_FRAME)
    joint = ET.SubElement(root, "joint", name=f"{CAMERA_OPTICAL_FRAME}_joint", type="fixed")
    ET.SubElement(joint, "parent", link=params.tool_frame)
    ET.SubElement(joint, "child", link=CAMERA_OPTICAL_FRAME)
    ET.SubElement(
        joint,
        "origin",
        xyz=" ".join(repr(float(v)) for v in X[:3, 3]),
        rpy=" ".join(repr(float(v)) for v in _rpy_of(X[:3, :3])),
    )
    ET.indent(tree)
    source = f"calibration {params.calibration_file}" if params.calibration_file else "no calibration"
    words = f"written by `pegbot model` (its urdf option) from {urdf} with {source}"
    note = f"<!-- {words.replace('--', '- -')} -->\n"  # "--" may not stand in an XML comment
    return '<?xml version="1.0"?>\n' + note + ET.tostring(root, encoding="unicode") + "\n"
