"""Scenarios: where the target board stands and what the simulated world is like.

World frame W: on the floor, x along the car's path, y to the left, z up; at t = 0 the
arm's yaw axis is at x = car.start_x. Every key has a default, so an empty file is a
valid scenario; an unknown key is an error that names it. Units: m, rad, grey levels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pegbot.models.clutter import Clutter, ClutterItem
from pegbot.models.exceptions import ParameterError
from pegbot.models.printing import PrintSpec
from pegbot.models.room import Light, Room
from pegbot.models.task import TaskSpec
from pegbot.models.toml_table import Table, read_toml


def hole_frame(p: np.ndarray, axis: np.ndarray) -> np.ndarray:
    """Pose (4x4) of a hole frame H at p: z_H along the axis (into the hole), x_H horizontal
    (x of the parent frame for a vertical axis)."""
    z = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    x = np.cross([0.0, 0.0, 1.0], z)
    if np.linalg.norm(x) < 1e-9:
        x = np.array([1.0, 0.0, 0.0])
    x /= np.linalg.norm(x)
    X = np.eye(4)
    X[:3, :3] = np.column_stack([x, np.cross(z, x), z])
    X[:3, 3] = p
    return X


@dataclass(frozen=True)
class TargetPlacement:
    """The hole: x (m along the path from the yaw axis at the start), lateral (m to the
    right of the yaw axis' line, to the hole's mouth), height (m above the floor), yaw (rad,
    the board turned about the vertical; 0 = facing the path squarely)."""

    x: float = 0.8
    lateral: float = 0.25
    height: float = 0.15
    yaw: float = 0.0
    present: bool = True


@dataclass(frozen=True)
class Flaws:
    """How the simulated robot differs from an ideal one, beyond its calibration errors.
    The defaults are the real robot's (README, "The simulated robot's flaws", gives the
    sources and the ranges `pegbot eval` draws from); `Flaws.ideal()` is for unit tests.

    camera_ideal: True renders depth from the colour camera's pose with constant noise
        (`Scenario.depth_noise_m`), no stereo effects, no exposure, blur or rolling shutter.
    servo_backlash_rad: play of each servo's horn outside its position loop (rad): its fit
        on the spline and the bracket (the gears' own backlash is inside the loop, the
        potentiometer being on the output shaft, and shows as the dead band's hysteresis).
    oscillator_scale: the PCA9685's true oscillator over the nominal 25 MHz: every pulse is
        shorter by this factor.
    track_slip: share of the commanded travel that the tracks lose (0-1).
    heading_drift_rad_per_m: the car's heading turns by this much per metre travelled (rad/m).
    """

    camera_ideal: bool = False
    servo_backlash_rad: float = 0.005
    oscillator_scale: float = 1.005
    track_slip: float = 0.05
    heading_drift_rad_per_m: float = 0.005

    @classmethod
    def ideal(cls) -> Flaws:
        return cls(True, 0.0, 1.0, 0.0, 0.0)


# a wide UVC lens (about 80 degrees across at 640x480), as a ChArUco calibration of such
# cameras finds it (k1 about -0.3)
UVC_LENS_DISTORTION = (-0.30, 0.09, 0.0, 0.0, -0.01)
MAX_LENS_K = 2.0  # no coefficient of a real lens's model is this large


@dataclass(frozen=True)
class Scenario:
    """A simulated world. Its default is a classroom's (`Room.classroom()`: ceiling lamps
    and a window with shadows and a glossy print, `Clutter.classroom()`, the target printed
    to fit the page, the camera's white balance on); `Scenario.kind()` is for unit tests."""

    seed: int = 0
    target: TargetPlacement = field(default_factory=TargetPlacement)
    car_start_x: float = 0.0
    depth_noise_m: float = 0.001
    pixel_noise: float = 2.0
    light_intensity: float = 1.0
    joint_offsets: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)
    camera_offset: tuple[float, float, float] = (0.0, 0.0, 0.0)
    camera_rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    flaws: Flaws = field(default_factory=Flaws)
    room: Room = field(default_factory=Room.classroom)
    clutter: Clutter = field(default_factory=Clutter.classroom)
    printed: PrintSpec = field(default_factory=PrintSpec.fit_to_page)
    white_balance: bool = True  # the colour camera's auto white balance (grey world), as the D435i's
    # a camera lens's distortion where the camera has one to draw (OpenCV's k1 k2 p1 p2 k3: a
    # wide UVC lens's, barrel; the D435i's colour stream comes rectified)
    lens_distortion: tuple[float, float, float, float, float] = UVC_LENS_DISTORTION
    file: Path | None = None

    @classmethod
    def kind(cls, **changes) -> Scenario:
        """The kind world, for unit tests and comparisons with results before it: two white
        directional lights, one along the camera's view (no shadow where it looks), a
        matte print to size and flat, nothing else on the board, no wall, no white balance;
        `changes` on top."""
        from dataclasses import replace

        world = cls(room=Room(), clutter=Clutter(), printed=PrintSpec(), white_balance=False)
        return replace(world, **changes)

    def p_WH(self) -> np.ndarray:
        """The hole's mouth in W (m)."""
        t = self.target
        return np.array([self.car_start_x + t.x, -t.lateral, t.height])

    def axis_W(self) -> np.ndarray:
        """The hole's axis in W (into the board): -y turned by the board's yaw."""
        y = self.target.yaw
        return np.array([math.sin(y), -math.cos(y), 0.0])

    def X_WH(self) -> np.ndarray:
        """Pose (4x4) of the hole frame H in W: z_H along the axis, x_H horizontal."""
        return hole_frame(self.p_WH(), self.axis_W())

    def X_CC_error(self) -> np.ndarray:
        """X_CC' (4x4): the true camera frame C' in the model's C, from the mount's offset
        (m) and rotation vector (rad), both in C."""
        from pegbot.models.calibration import X_CC_error

        return X_CC_error(self.camera_offset, self.camera_rotation)

    def with_changes(self, **changes) -> Scenario:
        from dataclasses import replace

        return replace(self, **changes)


# a scenario's lengths beyond these are a unit mistake (millimetres written for metres):
# a place in a room, a depth camera's noise, a camera mount's error (m), a horn's error (rad)
MAX_SCENE_M = 20.0
MAX_DEPTH_NOISE_M = 0.1
MAX_MOUNT_ERROR_M = 0.1
MAX_JOINT_OFFSET_RAD = 0.5


def _check_metres(table, key: str, value: float, limit: float, what: str) -> None:
    if abs(value) > limit:
        raise table.error(
            key, f"{value:g} m is over {limit:g} m {what}: scenario lengths are in metres (mm?)"
        )


def default_scenario(task: TaskSpec | None = None) -> Scenario:
    """The built-in scenario, its board where `task` puts it by default (None: the packaged
    robot's task)."""
    if task is None:
        return Scenario()
    return Scenario(target=TargetPlacement(lateral=task.default_lateral_m, height=task.default_height_m))


def scenario_from_dict(data: dict, file: Path | str = "<scenario>", task: TaskSpec | None = None) -> Scenario:
    """Validate a scenario given as a dict (the parsed TOML); what it leaves out is
    `default_scenario(task)`'s."""
    root = Table(data, file)
    d = default_scenario(task)
    seed = root.int("seed", d.seed)
    t = root.table("target", {})
    target = TargetPlacement(
        x=t.float("x", d.target.x),
        lateral=t.float("lateral", d.target.lateral, positive=True),
        height=t.float("height", d.target.height, positive=True),
        yaw=t.float("yaw", d.target.yaw),
        present=bool(t._get("present", True)),
    )
    if not isinstance(t.data.get("present", True), bool):
        raise t.error("present", "must be true or false")
    for name in ("x", "lateral", "height"):
        _check_metres(t, name, getattr(target, name), MAX_SCENE_M, "for a place in a room")
    if abs(target.yaw) > math.pi / 2:
        raise t.error("yaw", f"must be within +-pi/2 rad (the board faces the path), got {target.yaw}")
    t.finish()
    c = root.table("car", {})
    start_x = c.float("start_x", d.car_start_x)
    _check_metres(c, "start_x", start_x, MAX_SCENE_M, "for a place in a room")
    c.finish()
    f = d.flaws
    cam = root.table("camera", {})
    depth_noise = cam.float("depth_noise_m", d.depth_noise_m)
    pixel_noise = cam.float("pixel_noise", d.pixel_noise)
    if depth_noise < 0 or pixel_noise < 0:
        raise cam.error("depth_noise_m" if depth_noise < 0 else "pixel_noise", "must be >= 0")
    _check_metres(cam, "depth_noise_m", depth_noise, MAX_DEPTH_NOISE_M, "for a depth camera's noise")
    camera_ideal = _flag(cam, "ideal")
    white_balance = _flag(cam, "auto_white_balance", d.white_balance)
    lens = cam.floats("lens_distortion", 5, d.lens_distortion)
    if any(abs(k) > MAX_LENS_K for k in lens):
        raise cam.error(
            "lens_distortion", f"{list(lens)}: OpenCV's k1 k2 p1 p2 k3, each within +-{MAX_LENS_K}"
        )
    cam.finish()
    sv = root.table("servos", {})
    backlash = 0.0 if _flag(sv, "ideal") else sv.float("backlash_rad", f.servo_backlash_rad)
    if not 0 <= backlash < 0.2:
        raise sv.error("backlash_rad", f"must be in [0, 0.2) rad, got {backlash}")
    sv.finish()
    pca = root.table("pca9685", {})
    scale = 1.0 if _flag(pca, "ideal") else pca.float("oscillator_scale", f.oscillator_scale, positive=True)
    if not 0.8 <= scale <= 1.2:
        raise pca.error("oscillator_scale", f"must be within 0.8-1.2 (boards differ by a few %), got {scale}")
    pca.finish()
    tr = root.table("tracks", {})
    tracks_ideal = _flag(tr, "ideal")
    slip = 0.0 if tracks_ideal else tr.float("slip", f.track_slip)
    drift = 0.0 if tracks_ideal else tr.float("heading_drift_rad_per_m", f.heading_drift_rad_per_m)
    if not 0 <= slip < 1:
        raise tr.error("slip", f"must be in [0, 1), got {slip}")
    if abs(drift) > 0.2:
        raise tr.error("heading_drift_rad_per_m", f"must be within +-0.2 rad/m, got {drift}")
    tr.finish()
    flaws = Flaws(camera_ideal, backlash, scale, slip, drift)
    light = root.table("lighting", {})
    intensity = light.float("intensity", d.light_intensity, positive=True)
    light.finish()
    room = _room(root.table("room", {}), d.room)
    clutter = _clutter(root.table("clutter", {}), d.clutter)
    printed = _printed(root.table("print", {}), d.printed)
    cal = root.table("calibration_error", {})
    joint_offsets = cal.floats("joint_offsets", 4, d.joint_offsets)
    camera_offset = cal.floats("camera_offset", 3, d.camera_offset)
    camera_rotation = cal.floats("camera_rotation", 3, d.camera_rotation)
    _check_metres(
        cal,
        "camera_offset",
        float(np.max(np.abs(camera_offset))),
        MAX_MOUNT_ERROR_M,
        "for a camera mount's error",
    )
    if np.max(np.abs(joint_offsets)) > MAX_JOINT_OFFSET_RAD:
        raise cal.error(
            "joint_offsets",
            f"{list(joint_offsets)} rad: a servo horn is off by less than {MAX_JOINT_OFFSET_RAD:g} rad "
            "(degrees? give rad)",
        )
    if np.linalg.norm(camera_rotation) > 0.35:
        raise cal.error(
            "camera_rotation", f"must be under 0.35 rad (20 deg) in all, got {list(camera_rotation)}"
        )
    cal.finish()
    root.finish()
    return Scenario(
        seed=seed,
        target=target,
        car_start_x=start_x,
        depth_noise_m=depth_noise,
        pixel_noise=pixel_noise,
        light_intensity=intensity,
        joint_offsets=joint_offsets,
        camera_offset=camera_offset,
        camera_rotation=camera_rotation,
        flaws=flaws,
        room=room,
        clutter=clutter,
        printed=printed,
        white_balance=white_balance,
        lens_distortion=tuple(lens),
        file=Path(file) if file != "<scenario>" else None,
    )


def _entries(t: Table, name: str) -> list[Table] | None:
    """The array of tables `name` ([[t.name]]) as Tables, None when absent."""
    value = t._get(name, None)
    if value is None:
        return None
    if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
        raise t.error(name, f"must be an array of tables ([[{t.key(name)}]]), got {value!r}")
    return [Table(v, t.file, f"{t.key(name)}[{i}]") for i, v in enumerate(value)]


def _built(t: Table, name: str, make):
    """make() or, for its ValueError, the table's error naming `name`."""
    try:
        return make()
    except ValueError as e:
        raise t.error(name, str(e)) from None


def _kelvin(k: float) -> float | None:
    """A light's colour temperature (K) as a scenario gives it: 0 for white."""
    return None if k == 0.0 else k


def _room(t: Table, d: Room) -> Room:
    entries = _entries(t, "lights")
    lights = d.lights
    if entries is not None:
        lights, default = [], Light()
        for e in entries:
            position = e.floats("position_m", 3, default.position_m)
            for v in position:
                _check_metres(e, "position_m", v, MAX_SCENE_M, "for a place in a room")
            light = _built(
                e,
                "kind",
                lambda e=e, position=position: Light(
                    e.str("kind", default.kind),
                    position,
                    e.floats("direction", 3, default.direction),
                    e.float("intensity", default.intensity),
                    _kelvin(e.float("kelvin", default.kelvin or 0.0)),
                    e.float("cone_deg", default.cone_deg, positive=True),
                ),
            )
            e.finish()
            lights.append(light)
        lights = tuple(lights)
    shadows = _flag(t, "shadows", d.shadows)
    room = _built(
        t,
        "gloss",
        lambda: Room(
            lights,
            shadows,
            t.float("gloss", d.gloss),
            t.float("gloss_width_rad", d.gloss_width_rad),
            t.float("ambient", d.ambient),
        ),
    )
    t.finish()
    return room


def _clutter(t: Table, d: Clutter) -> Clutter:
    entries = _entries(t, "items")
    items = d.items
    if entries is not None:
        items = []
        for e in entries:
            position = e.floats("position_m", 2)
            for v in position:
                _check_metres(e, "position_m", v, MAX_SCENE_M, "for a place in a room")
            item = _built(
                e,
                "kind",
                lambda e=e, position=position: ClutterItem(
                    e.str("kind"), e.str("surface", "board"), position, e.float("radius_m"), e.int("seed", 0)
                ),
            )
            e.finish()
            items.append(item)
        items = tuple(items)
    wall = _flag(t, "wall", d.wall)
    grain = _flag(t, "desk_grain", d.desk_grain)
    clutter = _built(
        t, "wall_gap_m", lambda: Clutter(items, wall, t.float("wall_gap_m", d.wall_gap_m), grain)
    )
    t.finish()
    return clutter


def _printed(t: Table, d: PrintSpec) -> PrintSpec:
    p = _built(
        t,
        "scale",
        lambda: PrintSpec(
            t.float("scale", d.scale, positive=True),
            t.float("curl_rad", d.curl_rad),
            t.float("curl_axis_rad", d.curl_axis_rad),
            t.float("charuco_scale", d.charuco_scale, positive=True),
        ),
    )
    t.finish()
    return p


def _flag(t: Table, name: str, default: bool = False) -> bool:
    value = t._get(name, default)
    if not isinstance(value, bool):
        raise t.error(name, f"must be true or false, got {value!r}")
    return value


def load_scenario(path: Path | str | None = None, task: TaskSpec | None = None) -> Scenario:
    """Read a scenario file (TOML); None gives the default scenario. Its board where `task`
    (a robot's, `RobotParams.task`) puts it by default unless the file says."""
    if path is None:
        return default_scenario(task)
    path = Path(path)
    return scenario_from_dict(read_toml(path), path, task)


def _toml_bool(b: bool) -> str:
    return "true" if b else "false"


def _arr(v) -> str:
    return "[" + ", ".join(repr(float(x)) for x in v) + "]"


def _room_toml(room: Room) -> str:
    text = f"[room]\nshadows = {_toml_bool(room.shadows)}\ngloss = {room.gloss!r}\n"
    text += f"gloss_width_rad = {room.gloss_width_rad!r}\nambient = {room.ambient!r}\n\n"
    for light in room.lights:
        text += (
            f'[[room.lights]]\nkind = "{light.kind}"\nposition_m = {_arr(light.position_m)}\n'
            f"direction = {_arr(light.direction)}\nintensity = {light.intensity!r}\n"
            f"kelvin = {light.kelvin or 0.0!r}\ncone_deg = {light.cone_deg!r}\n\n"
        )
    return text


def _clutter_toml(c: Clutter) -> str:
    text = f"[clutter]\nwall = {_toml_bool(c.wall)}\nwall_gap_m = {c.wall_gap_m!r}\n"
    text += f"desk_grain = {_toml_bool(c.desk_grain)}\n"
    text += "items = [\n" if c.items else "items = []\n"
    for i in c.items:
        text += (
            f'  {{ kind = "{i.kind}", surface = "{i.surface}", position_m = {_arr(i.position_m)}, '
            f"radius_m = {i.radius_m!r}, seed = {i.seed} }},\n"
        )
    return text + ("]\n\n" if c.items else "\n")


def scenario_to_toml(s: Scenario) -> str:
    """The scenario as TOML text (every key written)."""
    t = s.target

    def arr(v):
        return "[" + ", ".join(repr(float(x)) for x in v) + "]"

    return (
        f"seed = {s.seed}\n\n[target]\nx = {t.x!r}\nlateral = {t.lateral!r}\nheight = {t.height!r}\n"
        f"yaw = {t.yaw!r}\npresent = {'true' if t.present else 'false'}\n\n"
        f"[car]\nstart_x = {s.car_start_x!r}\n\n"
        f"[camera]\nideal = {_toml_bool(s.flaws.camera_ideal)}\ndepth_noise_m = {s.depth_noise_m!r}\n"
        f"pixel_noise = {s.pixel_noise!r}\nauto_white_balance = {_toml_bool(s.white_balance)}\n"
        f"lens_distortion = {arr(s.lens_distortion)}\n\n"
        f"[servos]\nbacklash_rad = {s.flaws.servo_backlash_rad!r}\n\n"
        f"[pca9685]\noscillator_scale = {s.flaws.oscillator_scale!r}\n\n"
        f"[tracks]\nslip = {s.flaws.track_slip!r}\n"
        f"heading_drift_rad_per_m = {s.flaws.heading_drift_rad_per_m!r}\n\n"
        f"[lighting]\nintensity = {s.light_intensity!r}\n\n"
        + _room_toml(s.room)
        + _clutter_toml(s.clutter)
        + f"[print]\nscale = {s.printed.scale!r}\ncurl_rad = {s.printed.curl_rad!r}\n"
        f"curl_axis_rad = {s.printed.curl_axis_rad!r}\ncharuco_scale = {s.printed.charuco_scale!r}\n\n"
        f"[calibration_error]\njoint_offsets = {arr(s.joint_offsets)}\n"
        f"camera_offset = {arr(s.camera_offset)}\n"
        f"camera_rotation = {arr(s.camera_rotation)}\n"
    )


__all__ = [
    "ParameterError",
    "Flaws",
    "Scenario",
    "TargetPlacement",
    "hole_frame",
    "load_scenario",
    "scenario_from_dict",
    "scenario_to_toml",
]
