"""The robot as a recording describes it (REP 105): one URDF of the base and the arm, the
base's root link named `base_link` and the arm's mounted on it at p_CarB, and the tf tree
it gives, split into the transforms the joints move (/tf) and the fixed ones (/tf_static).
Lengths in m, angles in rad."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pegbot.models import RobotParams
from pegbot.models.urdf_arm import calibrated_urdf, chain, joint_transforms, joints_of
from pegbot.recording import topics as T

ARM_MOUNT_JOINT = "arm_mount"  # the fixed joint from the base's root to the arm's


def arm_link(name: str) -> str:
    """The tf name of one of the arm's links: its own, but `base_link`, which REP 105 gives
    the mobile base, is `arm_base_link`."""
    return "arm_base_link" if name == T.BASE_LINK else name


def _renamed(root: ET.Element, names: dict[str, str]) -> None:
    for el in root.iter():
        if el.tag in ("link",) and el.get("name") in names:
            el.set("name", names[el.get("name")])
        if el.tag in ("parent", "child") and el.get("link") in names:
            el.set("link", names[el.get("link")])


def _root_link(root: ET.Element) -> str:
    children = {c.get("link") for c in root.iter("child")}
    roots = [link.get("name") for link in root.iter("link") if link.get("name") not in children]
    return roots[0]


@dataclass(frozen=True)
class Description:
    """The recording's URDF (text), the arm's tf link names, and the fixed transforms
    (parent, child, X_PC 4x4) of every fixed joint in it."""

    urdf: str
    arm_base: str
    static: list[tuple[str, str, np.ndarray]]


def describe(params: RobotParams) -> Description:
    """The base's URDF with its root renamed `base_link`, the arm's (as the calibration in
    force has it, `calibrated_urdf`) with its links named by `arm_link`, the arm's root
    fixed on `base_link` at p_CarB."""
    arm = ET.fromstring(calibrated_urdf(params))
    car = ET.parse(params.car_urdf).getroot()
    arm_names = {link.get("name"): arm_link(link.get("name")) for link in arm.iter("link")}
    _renamed(arm, arm_names)
    car_root = _root_link(car)
    _renamed(car, {car_root: T.BASE_LINK})
    robot = ET.Element("robot", name=f"pegbot_{params.name}")
    seen_materials = set()
    for part in (car, arm):
        for el in part:
            if el.tag == "material":
                if el.get("name") in seen_materials:
                    continue
                seen_materials.add(el.get("name"))
            robot.append(el)
    arm_base = arm_names[params.base_frame]
    mount = ET.SubElement(robot, "joint", name=ARM_MOUNT_JOINT, type="fixed")
    ET.SubElement(mount, "parent", link=T.BASE_LINK)
    ET.SubElement(mount, "child", link=arm_base)
    ET.SubElement(mount, "origin", xyz=" ".join(repr(float(v)) for v in params.p_CarB), rpy="0 0 0")
    ET.indent(robot)
    text = '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"
    static = [
        (j.parent, j.child, j.X_PJ)
        for j in joints_of(robot, Path(f"{params.name} (recording)")).values()
        if j.type == "fixed"
    ]
    return Description(text, arm_base, static)


class ArmTree:
    """The arm's moving transforms for /tf at its angles q (rad): the chain's revolute
    joints, under their tf names."""

    def __init__(self, params: RobotParams):
        self._chain = chain(
            params.arm_urdf, params.base_frame, params.joint_names, params.tool_frame, params.held_joints
        )
        self._names = params.joint_names
        self._moving = [
            (k, arm_link(j.parent), arm_link(j.child))
            for k, (j, _) in enumerate(self._chain)
            if j.type != "fixed"
        ]

    def moving(self, q: np.ndarray) -> list[tuple[str, str, np.ndarray]]:
        X = joint_transforms(self._chain, self._names, q)
        return [(parent, child, X[k][2]) for k, parent, child in self._moving]
