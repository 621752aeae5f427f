"""A new arm of the packaged kind without CAD: a yaw servo, then three parallel pitch joints
whose links are aluminium brackets with the next servo at their far end, the peg and the
camera on the last. From the link lengths (m) it writes the URDF (box links, servo bodies,
inertias from the boxes) and a robot.toml beside it; masses default to the packaged arm's
per-metre figures. Units: m, kg, kg m^2, rad.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pegbot.models.exceptions import ParameterError
from pegbot.models.params import DEFAULT_PARAMS_FILE

SERVO_BOX_M = (0.0407, 0.0197, 0.0429)  # an MG996R's body (m)
SERVO_MASS_KG = 0.055
BRACKET_SECTION_M = (0.025, 0.03)  # a link bracket's width and height (m)
# the packaged brackets' mass per metre of length (kg/m): 30 g over 100.4 mm, 45 g over 170 mm,
# 20 g over 75 mm
BRACKET_KG_PER_M = (0.030 / 0.1004, 0.045 / 0.170, 0.020 / 0.075)
PEG_RADIUS_M = 0.004
PEG_LENGTH_M = 0.020
PEG_MASS_KG = 0.010
CAMERA_BOX_M = (0.025, 0.025, 0.090)
CAMERA_MASS_KG = 0.072
CAMERA_AT_M = (-0.0375, 0.04)  # the camera box's centre in link 4 (m, behind and above the wrist)
CAMERA_BRACKET_BOX_M = (0.025, 0.015, 0.02)
CAMERA_BRACKET_AT_M = (-0.0375, 0.02)
CAMERA_BRACKET_MASS_KG = 0.010
CAMERA_FACE_BEHIND_WRIST_M = 0.0245  # the camera frame C: the box's front face, behind the wrist
LINK4_BRACKET_Y_M = -0.02  # link 4's bracket runs below the link's axis, clear of the view
MAX_LENGTH_M = 1.0
# a pitch link of a hobby-servo arm weighs less than this (kg); more is a unit mistake
MAX_LINK_MASS_KG = 5.0
MIN_A4_M = PEG_LENGTH_M + 0.02  # the last link carries the peg and a bracket before it


@dataclass(frozen=True)
class Box:
    """A solid box: size (m), centre in its link (m), mass (kg)."""

    size: tuple[float, float, float]
    centre: tuple[float, float, float]
    mass: float

    def inertia_about(self, p: np.ndarray) -> np.ndarray:
        """(3, 3) inertia (kg m^2) about point p (m) of the link frame."""
        x, y, z = self.size
        I_c = self.mass / 12.0 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])
        r = np.asarray(self.centre) - p
        return I_c + self.mass * (r @ r * np.eye(3) - np.outer(r, r))


def combine(boxes: list[Box]) -> tuple[float, np.ndarray, np.ndarray]:
    """Mass (kg), centre of mass (m) and inertia about it (kg m^2) of boxes in one link."""
    m = sum(b.mass for b in boxes)
    com = sum(b.mass * np.asarray(b.centre) for b in boxes) / m
    return m, com, sum(b.inertia_about(com) for b in boxes)


@dataclass(frozen=True)
class ArmDesign:
    """An arm of the packaged kind: d1 (m) from the yaw servo's horn to the shoulder axis,
    a = (a2, a3, a4) (m) the pitch links' lengths (shoulder to elbow, elbow to wrist, wrist
    to the peg's tip), and each pitch link's mass (kg: bracket, the servo at its end or, on
    the last, the peg and the camera); None: brackets at the packaged arm's mass per metre."""

    a_m: tuple[float, float, float]
    d1_m: float = 0.023
    link_mass_kg: tuple[float, float, float] | None = None

    def __post_init__(self):
        for name, v in [*zip(("a2", "a3", "a4"), self.a_m, strict=True), ("d1", self.d1_m)]:
            if not (math.isfinite(v) and v > 0.0):
                raise ParameterError("<arm design>", name, f"{v} m: a link length must be positive")
            if v > MAX_LENGTH_M:
                raise ParameterError("<arm design>", name, f"{v} m is over {MAX_LENGTH_M:g} m: metres?")
        if self.a_m[2] < MIN_A4_M:
            raise ParameterError(
                "<arm design>",
                "a4",
                f"{self.a_m[2]} m: the last link must carry the {PEG_LENGTH_M * 1000:g} mm peg and a "
                f"bracket, at least {MIN_A4_M} m",
            )
        if self.link_mass_kg is not None:
            fixed = self._fixed_masses()
            for i, (m, least) in enumerate(zip(self.link_mass_kg, fixed, strict=True)):
                if not (math.isfinite(m) and m > least):
                    raise ParameterError(
                        "<arm design>",
                        f"link_mass[{i + 2}]",
                        f"{m} kg: link {i + 2} carries {least:.3f} kg of servo, peg or camera; give more",
                    )
                if m > MAX_LINK_MASS_KG:
                    raise ParameterError(
                        "<arm design>",
                        f"link_mass[{i + 2}]",
                        f"{m:g} kg is over {MAX_LINK_MASS_KG:g} kg for a link of a hobby-servo arm: kg?",
                    )

    @staticmethod
    def _fixed_masses() -> tuple[float, float, float]:
        """What each pitch link carries besides its bracket (kg)."""
        return (SERVO_MASS_KG, SERVO_MASS_KG, PEG_MASS_KG + CAMERA_MASS_KG + CAMERA_BRACKET_MASS_KG)

    def bracket_lengths(self) -> tuple[float, float, float]:
        a2, a3, a4 = self.a_m
        return a2, a3, a4 - PEG_LENGTH_M

    def bracket_masses(self) -> tuple[float, float, float]:
        """Each pitch link's bracket mass (kg): given link mass less what it carries, or the
        packaged per-metre figure times its length."""
        if self.link_mass_kg is not None:
            return tuple(m - f for m, f in zip(self.link_mass_kg, self._fixed_masses(), strict=True))
        return tuple(k * b for k, b in zip(BRACKET_KG_PER_M, self.bracket_lengths(), strict=True))

    def mass_kg(self) -> float:
        """The moving arm's mass (kg): the three pitch links (the yaw's link 1 as packaged)."""
        return float(sum(self.bracket_masses()) + sum(self._fixed_masses()))

    def link_boxes(self) -> list[tuple[list[Box], list[Box], list[tuple[str, Box]]]]:
        """Per pitch link: its inertial boxes, its visual boxes and its named collision boxes."""
        (a2, a3, _), (b2, b3, b4) = self.a_m, self.bracket_lengths()
        m2, m3, m4 = self.bracket_masses()
        w, h = BRACKET_SECTION_M
        out = []
        for a, b, m in ((a2, b2, m2), (a3, b3, m3)):
            bracket = Box((b, w, h), (b / 2, 0.0, 0.0), m)
            servo = Box(SERVO_BOX_M, (a, 0.0, 0.0), SERVO_MASS_KG)
            reach = max(b - 0.045, 0.01)  # clear of the servos at either end
            out.append(
                ([bracket, servo], [bracket, servo], [("", Box((reach, w, h), (b / 2, 0.0, 0.0), 0.0))])
            )
        bracket = Box((b4, 0.02, h), (b4 / 2, LINK4_BRACKET_Y_M, 0.0), m4)
        peg = Box(
            (PEG_LENGTH_M, 2 * PEG_RADIUS_M, 2 * PEG_RADIUS_M), (b4 + PEG_LENGTH_M / 2, 0.0, 0.0), PEG_MASS_KG
        )
        camera = Box(CAMERA_BOX_M, (*CAMERA_AT_M, 0.0), CAMERA_MASS_KG)
        holder = Box(CAMERA_BRACKET_BOX_M, (*CAMERA_BRACKET_AT_M, 0.0), CAMERA_BRACKET_MASS_KG)
        beam = Box((max(b4 - 0.02, 0.01), 0.02, h), (b4 / 2, LINK4_BRACKET_Y_M, 0.0), 0.0)
        out.append(
            (
                [bracket, peg, camera, holder],
                [bracket, holder, camera],
                [("link4_beam", beam), ("camera", camera)],
            )
        )
        return out

    def p_EC(self) -> tuple[float, float, float]:
        """The camera frame C's origin in the tool frame E (m): the camera box's front face."""
        return (-(self.a_m[2] + CAMERA_FACE_BEHIND_WRIST_M), CAMERA_AT_M[1], 0.0)

    def urdf(self) -> str:
        """The arm's URDF: the packaged arm's base, yaw and link 1, then these pitch links."""
        a2, a3, a4 = self.a_m
        d1 = self.d1_m
        links = self.link_boxes()
        parts = [
            _HEAD.format(a2=a2, a3=a3, a4=a4, d1=d1, mass=self.mass_kg()),
            _BASE_AND_YAW.format(d1=d1, d1_half=d1 / 2),
        ]
        joints = [
            (
                "shoulder",
                "link1",
                "link2",
                f"0 0 {_f(d1)}",
                "1.5707963267948966 0 0",
                "0.0",
                "3.141592653589793",
            ),
            (
                "elbow",
                "link2",
                "link3",
                f"{_f(a2)} 0 0",
                "0 0 0",
                "-2.9670597283903604",
                "0.17453292519943295",
            ),
            (
                "wrist",
                "link3",
                "link4",
                f"{_f(a3)} 0 0",
                "0 0 0",
                "-1.5707963267948966",
                "1.5707963267948966",
            ),
        ]
        for (name, parent, child, xyz, rpy, lo, hi), (inertial, visuals, collisions) in zip(
            joints, links, strict=True
        ):
            parts.append(_JOINT.format(name=name, parent=parent, child=child, xyz=xyz, rpy=rpy, lo=lo, hi=hi))
            parts.append(
                _link(
                    child,
                    inertial,
                    visuals,
                    collisions,
                    peg_at=a4 - PEG_LENGTH_M / 2 if child == "link4" else None,
                )
            )
        parts.append(_TOOL.format(a4=_f(a4)))
        return "".join(parts)

    def robot_toml(self, packaged: str | None = None) -> str:
        """robot.toml for this arm: the packaged one's servos, camera, car and the rest, its
        URDF beside it, no [arm.dh] (read from the URDF), the camera mount at the new link 4."""
        text = packaged if packaged is not None else DEFAULT_PARAMS_FILE.read_text()
        text = re.sub(r"^\[robot\]\nname = .*\n\n", "", text, flags=re.M)  # the builder's robot names itself
        text = re.sub(r"\n\[arm\.dh\]\n(?:#.*\n|alpha.*\n|a = .*\n|d = .*\n)*", "\n", text)
        p = self.p_EC()
        text = re.sub(r"^p_EC = \[.*\]$", f"p_EC = [{_f(p[0])}, {_f(p[1])}, {_f(p[2])}]", text, flags=re.M)
        head = (
            f"# Written by `pegbot model new`: a2, a3, a4 = {_f(self.a_m[0])}, {_f(self.a_m[1])}, "
            f"{_f(self.a_m[2])} m, d1 = {_f(self.d1_m)} m;\n"
            "# the arm in arm.urdf beside this file (its DH table is read from the URDF's joints).\n"
        )
        return head + text


def _f(x: float) -> str:
    return f"{x:.6g}"


def _vec(v) -> str:
    return " ".join(_f(float(x)) for x in v)


def _link(name, inertial: list[Box], visuals: list[Box], collisions, peg_at=None) -> str:
    m, com, I = combine(inertial)
    lines = [f'  <link name="{name}">\n    <inertial>\n      <origin xyz="{_vec(com)}"/>\n']
    lines.append(f'      <mass value="{_f(m)}"/>\n')
    lines.append(
        f'      <inertia ixx="{_f(I[0, 0])}" ixy="{_f(I[0, 1])}" ixz="{_f(I[0, 2])}" iyy="{_f(I[1, 1])}" '
        f'iyz="{_f(I[1, 2])}" izz="{_f(I[2, 2])}"/>\n    </inertial>\n'
    )
    for b in visuals:
        lines.append(
            f'    <visual>\n      <origin xyz="{_vec(b.centre)}"/>\n'
            f'      <geometry><box size="{_vec(b.size)}"/>'
            '</geometry>\n      <material name="aluminium"/>\n    </visual>\n'
        )
    for label, b in collisions:
        attr = f' name="{label}"' if label else ""
        lines.append(
            f'    <collision{attr}>\n      <origin xyz="{_vec(b.centre)}"/>\n'
            f'      <geometry><box size="{_vec(b.size)}"/>'
            "</geometry>\n    </collision>\n"
        )
    if peg_at is not None:
        peg = (
            f'      <origin xyz="{_f(peg_at)} 0 0" rpy="0 1.5707963267948966 0"/>\n'
            f'      <geometry><cylinder radius="{_f(PEG_RADIUS_M)}" length="{_f(PEG_LENGTH_M)}"/>'
            "</geometry>\n"
        )
        lines.append(f'    <visual>\n{peg}      <material name="peg_brass"/>\n    </visual>\n')
        lines.append(f'    <collision name="peg">\n{peg}    </collision>\n')
    lines.append("  </link>\n\n")
    return "".join(lines)


_HEAD = """<?xml version="1.0"?>
<!--
  Written by `pegbot model new`: the packaged arm's kind (a yaw servo, then three parallel
  pitch joints, MG996R hobby servos) with a2 = {a2:.6g} m, a3 = {a3:.6g} m, a4 = {a4:.6g} m,
  d1 = {d1:.6g} m; pitch links {mass:.4g} kg. Link frames are the standard (distal) DH frames.
  "base_link" is the arm's base frame B; "tool" is frame E at the peg's tip. Inertias are
  those of the links' boxes. Units: m, kg, kg m^2, rad, rad/s, N m.
-->
<robot name="pegbot_arm">
  <material name="servo_black"><color rgba="0.1 0.1 0.1 1"/></material>
  <material name="aluminium"><color rgba="0.75 0.75 0.78 1"/></material>
  <material name="camera_grey"><color rgba="0.3 0.3 0.35 1"/></material>
  <material name="peg_brass"><color rgba="0.85 0.65 0.2 1"/></material>

"""

_BASE_AND_YAW = """  <link name="base_link">
    <inertial>
      <origin xyz="0 0 -0.0215"/>
      <mass value="0.055"/>
      <inertia ixx="1.02e-05" ixy="0" ixz="0" iyy="1.61e-05" iyz="0" izz="9.4e-06"/>
    </inertial>
    <visual>
      <origin xyz="0 0 -0.0215"/>
      <geometry><box size="0.0407 0.0197 0.0429"/></geometry>
      <material name="servo_black"/>
    </visual>
    <collision>
      <origin xyz="0 0 -0.0215"/>
      <geometry><box size="0.0407 0.0197 0.0429"/></geometry>
    </collision>
  </link>

  <joint name="yaw" type="revolute">
    <parent link="base_link"/>
    <child link="link1"/>
    <origin xyz="0 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-3.141592653589793" upper="0.0" effort="1.08" velocity="7.48"/>
  </joint>

  <link name="link1">
    <inertial>
      <origin xyz="0 0 {d1_half:.6g}"/>
      <mass value="0.075"/>
      <inertia ixx="2.12541e-05" ixy="0" ixz="0" iyy="1.72643e-05" iyz="0" izz="1.58806e-05"/>
    </inertial>
    <visual>
      <origin xyz="0 0 {d1:.6g}"/>
      <geometry><box size="0.0197 0.0429 0.0407"/></geometry>
      <material name="servo_black"/>
    </visual>
    <collision>
      <origin xyz="0 0 {d1:.6g}"/>
      <geometry><box size="0.0197 0.0429 0.0407"/></geometry>
    </collision>
  </link>

"""

_JOINT = """  <joint name="{name}" type="revolute">
    <parent link="{parent}"/>
    <child link="{child}"/>
    <origin xyz="{xyz}" rpy="{rpy}"/>
    <axis xyz="0 0 1"/>
    <limit lower="{lo}" upper="{hi}" effort="1.08" velocity="7.48"/>
  </joint>

"""

_TOOL = """  <joint name="tool_mount" type="fixed">
    <parent link="link4"/>
    <child link="tool"/>
    <origin xyz="{a4} 0 0" rpy="0 0 0"/>
  </joint>

  <link name="tool"/>
</robot>
"""


def write_arm(design: ArmDesign, out_dir: Path) -> tuple[Path, Path]:
    """Write DIR/robot.toml, DIR/arm.urdf and DIR/car.urdf (the packaged car), each
    atomically; returns the robot.toml and URDF paths."""
    import os

    out_dir.mkdir(parents=True, exist_ok=True)
    files = {
        "arm.urdf": design.urdf(),
        "robot.toml": design.robot_toml(),
        "car.urdf": (DEFAULT_PARAMS_FILE.parent / "car.urdf").read_text(),
    }
    for name, text in files.items():
        tmp = out_dir / f".{name}.part"
        tmp.write_text(text)
        os.replace(tmp, out_dir / name)
    return out_dir / "robot.toml", out_dir / "arm.urdf"
