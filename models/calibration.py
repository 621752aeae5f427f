"""calibration.toml: what a robot's measurement changes in its model, as an overlay of
robot.toml.

The file holds robot.toml keys (and only those that a measurement may change, with the
shapes robot.toml gives them) plus a `[calibration]` table saying what was measured:

    [calibration]                  # written by `pegbot calibrate`; read for information
    method = "arm"                 # or "servo"
    views = 20
    residual_px = 0.31             # RMS reprojection error of the views (px)
    joint_offsets_rad = [...]      # the estimates the overlay applies (true - model)
    ...
    [servos.elbow]
    joint_zero_horn_rad = 2.97     # rad
    pulse_us = [503.1, 2512.4]     # us at horn_angle_rad, commanded
    [camera]
    R_EC = [[...], [...], [...]]
    p_EC = [...]                   # m
    [servo]
    play_rad = 0.0061              # rad: the horns' play, measured (`calibrate arm`)

Sign conventions (those of the scenario's `[calibration_error]`): a joint offset is the
true joint angle minus the model's (rad); the camera's offset t (m) and rotation r (rad,
a rotation vector) are the true camera frame C' in the model's C, X_CC' = [R(r) | t].

Each robot keeps its own calibrations, named by the robot (robot.toml's `[robot] name`)
and an id its builder gives (`--id`, default "default"), and `[calibration]` says for which
robot and where each was made (`robot`, `id`, `source`: "simulation" or the port):

    ~/.config/pegbot/calibration/ROBOT/ID.toml       # the real robot's: every command reads it
    ~/.config/pegbot/calibration/ROBOT/sim/ID.toml   # made in simulation: only the simulator

Where a command looks when `--calibration` is not given: `$PEGBOT_CALIBRATION` when set
(an empty value: none), else the robot's file for its id (the simulator's: `sim/`) when it
exists, else, for the packaged robot, `~/.config/pegbot/calibration.toml` (the one file of
every robot before this layout) when it exists. A calibration of another robot is refused
everywhere; one made in simulation by every command that drives the real robot.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from pegbot.models.exceptions import ParameterError

CALIBRATION_ENV = "PEGBOT_CALIBRATION"
CALIBRATABLE = {
    "servos": ("pulse_us", "horn_angle_rad", "joint_zero_horn_rad"),
    "camera": ("R_EC", "p_EC", "width", "height", "fx", "fy", "cx", "cy"),
    "servo": ("play_rad",),
}
META_TABLE = "calibration"


SIMULATION = "simulation"  # [calibration] source of a calibration made in simulation
DEFAULT_ID = "default"  # the calibration of a robot that its builder gave no --id


def config_dir() -> Path:
    """$XDG_CONFIG_HOME/pegbot (~/.config/pegbot)."""
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "pegbot"


def legacy_calibration_file() -> Path:
    """The one calibration file of every robot before each robot kept its own:
    ~/.config/pegbot/calibration.toml. Read as the packaged robot's."""
    return config_dir() / "calibration.toml"


def robot_calibration_file(robot: str, ident: str = DEFAULT_ID, simulated: bool = False) -> Path:
    """Robot `robot`'s calibration `ident`: ~/.config/pegbot/calibration/ROBOT/ID.toml, or,
    made in simulation, ~/.config/pegbot/calibration/ROBOT/sim/ID.toml (what the simulator
    reads; no real robot's command reads it)."""
    folder = config_dir() / "calibration" / robot
    return (folder / "sim" if simulated else folder) / f"{ident}.toml"


def default_calibration_path(
    robot: str, ident: str = DEFAULT_ID, simulated: bool = False, packaged: bool = False
) -> tuple[Path | None, str | None]:
    """The calibration a command reads without `--calibration`, and a line to say when it
    is a file from before calibrations were kept per robot: $PEGBOT_CALIBRATION when set
    (empty: none), else `robot_calibration_file` when it exists, else (the packaged robot,
    not in simulation) `legacy_calibration_file` when it exists."""
    env = os.environ.get(CALIBRATION_ENV)
    if env is not None:
        return (Path(env) if env.strip() else None), None
    path = robot_calibration_file(robot, ident, simulated)
    if path.is_file():
        return path, None
    legacy = legacy_calibration_file()
    if packaged and not simulated and legacy.is_file():
        return legacy, (
            f"reading {legacy} as {robot}'s calibration (a file from before each robot kept its own; "
            f"the next pegbot calibrate writes {path})"
        )
    return None, None


def default_write_path(robot: str, ident: str = DEFAULT_ID, simulated: bool = False) -> Path:
    """Where `pegbot calibrate` writes without `--out` or `--calibration`: the file the
    commands will then read, `$PEGBOT_CALIBRATION` when set and not empty, else
    `robot_calibration_file`."""
    env = os.environ.get(CALIBRATION_ENV)
    return Path(env) if env and env.strip() else robot_calibration_file(robot, ident, simulated)


def calibration_meta(path: Path | str) -> dict:
    """The `[calibration]` table of the calibration file at `path` ({} without one)."""
    from pegbot.models.toml_table import read_toml

    meta = read_toml(path).get(META_TABLE, {})
    return meta if isinstance(meta, dict) else {}


def made_in_simulation(meta: dict) -> bool:
    """Whether a calibration's `[calibration]` table says it was made in simulation."""
    return meta.get("source") == SIMULATION


def check_calibration_for(path: Path | str, robot: str, drives_robot: bool) -> None:
    """CalibrationMismatchError unless the calibration at `path` may be read for robot
    `robot` by a command that drives the real robot (`drives_robot`) or not: made for that
    robot (a file naming none, written by hand or before calibrations named their robot,
    is the reader's choice), and not made in simulation when it drives the real one."""
    from pegbot.models.exceptions import CalibrationMismatchError

    meta = calibration_meta(path)
    made_for, source = meta.get("robot"), meta.get("source")
    if made_for is not None and made_for != robot:
        raise CalibrationMismatchError(
            path, made_for, robot, source,
            f"a calibration of robot {made_for!r}, not of {robot!r}: calibrate {robot} (pegbot calibrate) "
            "or pass --calibration none",
        )  # fmt: skip
    if drives_robot and made_in_simulation(meta):
        raise CalibrationMismatchError(
            path, made_for, robot, source,
            "made in simulation (pegbot calibrate --sim): a command that drives the real robot never "
            "reads one; calibrate the robot itself (pegbot calibrate arm --port P) or pass "
            "--calibration none",
        )  # fmt: skip


def overlay(base: dict, cal: dict, cal_file: Path, params) -> dict:
    """robot.toml's dict `base` with the calibration file's keys put over it. Every key must
    be one a calibration may change (`CALIBRATABLE`), for a joint of `params`, with the
    base's shape and type; else `ParameterError` naming the calibration file and the key."""
    merged = {k: (dict(v) if isinstance(v, dict) else v) for k, v in base.items()}
    for name, value in cal.items():
        if name == META_TABLE:
            if not isinstance(value, dict):
                raise ParameterError(cal_file, name, "must be a table")
            continue
        if name not in CALIBRATABLE:
            raise ParameterError(
                cal_file, name, f"a calibration may change only {sorted(CALIBRATABLE)} (and [{META_TABLE}])"
            )
        if not isinstance(value, dict):
            raise ParameterError(cal_file, name, "must be a table")
        if name == "servos":
            merged["servos"] = {j: dict(t) for j, t in base["servos"].items()}
            for joint, table in value.items():
                if joint not in params.joint_names:
                    raise ParameterError(
                        cal_file,
                        f"servos.{joint}",
                        f"no such joint; the robot's are {list(params.joint_names)}",
                    )
                if not isinstance(table, dict):
                    raise ParameterError(cal_file, f"servos.{joint}", "must be a table")
                _put(merged["servos"][joint], table, CALIBRATABLE["servos"], cal_file, f"servos.{joint}")
        else:
            _put(merged[name], value, CALIBRATABLE[name], cal_file, name)
    return merged


def _put(target: dict, source: dict, allowed: tuple[str, ...], file: Path, prefix: str) -> None:
    for key, value in source.items():
        dotted = f"{prefix}.{key}"
        if key not in allowed:
            raise ParameterError(file, dotted, f"not a calibrated key; allowed here: {list(allowed)}")
        want = np.shape(target[key])
        try:
            got = np.shape(np.asarray(value, dtype=float))
        except (TypeError, ValueError):
            raise ParameterError(file, dotted, f"must be numbers shaped as robot.toml's {want}") from None
        if got != want or isinstance(value, bool):
            raise ParameterError(
                file, dotted, f"has shape {got}, robot.toml's has {want}; was the file made for this robot?"
            )
        if not np.all(np.isfinite(np.asarray(value, dtype=float))):
            raise ParameterError(file, dotted, f"must be finite, got {value!r}")
        if isinstance(target[key], int) and not isinstance(value, int):
            raise ParameterError(file, dotted, f"must be an integer, got {value!r}")
        target[key] = value


def rotation_vector_matrix(r) -> np.ndarray:
    """The rotations (..., 3, 3) of rotation vectors `r` (..., 3) rad: axis times angle."""
    from scipy.spatial.transform import Rotation

    r = np.asarray(r, dtype=float)
    return Rotation.from_rotvec(r.reshape(-1, 3)).as_matrix().reshape(r.shape[:-1] + (3, 3))


def rotvec_pose(rotation_rad, p_m) -> np.ndarray:
    """The pose (4x4) [R(rotation_rad) | p_m]: a rotation vector (rad) and a translation (m)."""
    X = np.eye(4)
    X[:3, :3] = rotation_vector_matrix(rotation_rad)
    X[:3, 3] = np.asarray(p_m, dtype=float)
    return X


def X_CC_error(offset_m, rotation_rad) -> np.ndarray:
    """X_CC' (4x4): the true camera frame C' in the model's C, from an offset (m, in C) and
    a rotation vector (rad, in C)."""
    return rotvec_pose(rotation_rad, offset_m)


def arm_overlay(
    params,
    joint_offsets_rad,
    camera_offset_m,
    camera_rotation_rad,
    oscillator_scale: float = 1.0,
    play_rad: float | None = None,
) -> dict:
    """The robot.toml keys that make `params`' model the measured robot: each servo's
    horn zero moved by its joint offset (true = model + offset, so the horn angle for a
    joint angle q is that the model gave for q - offset), its pulses scaled by the PCA9685's
    measured oscillator scale (the board's pulses are that much shorter than commanded),
    the camera mount X_EC' = X_EC X_CC', and, when given, the horns' measured play (rad;
    a negative estimate, within its noise of none, is written as 0)."""
    delta = np.asarray(joint_offsets_rad, dtype=float)
    servos = {}
    for j, c in enumerate(params.calibrations):
        servos[c.joint] = {
            "joint_zero_horn_rad": float(c.joint_zero_horn_rad - c.direction * delta[j]),
            "pulse_us": [float(p * oscillator_scale) for p in c.pulse_us],
        }
    X = params.camera.X_EC @ X_CC_error(camera_offset_m, camera_rotation_rad)
    U, _, Vt = np.linalg.svd(X[:3, :3])  # exactly orthonormal, as robot.toml's check wants
    R = U @ Vt
    tables = {
        "servos": servos,
        "camera": {"R_EC": [[float(x) for x in row] for row in R], "p_EC": [float(x) for x in X[:3, 3]]},
    }
    if play_rad is not None:
        tables["servo"] = {"play_rad": max(0.0, float(play_rad))}
    return tables


def servo_overlay(joint: str, pulse_us, horn_angle_rad) -> dict:
    """The robot.toml keys of a two-point servo calibration: pulses (us, commanded) at two
    horn angles (rad)."""
    return {
        "servos": {
            joint: {
                "pulse_us": [float(p) for p in pulse_us],
                "horn_angle_rad": [float(a) for a in horn_angle_rad],
            }
        }
    }


def merge_overlays(*overlays: dict) -> dict:
    """Overlays combined, later keys over earlier ones (tables merged key by key)."""
    out: dict = {}
    for o in overlays:
        for name, table in o.items():
            if not isinstance(table, dict):
                out[name] = table
                continue
            dest = out.setdefault(name, {})
            for k, v in table.items():
                if isinstance(v, dict):
                    dest.setdefault(k, {}).update(v)
                else:
                    dest[k] = v
    return out


def current_overlay(params) -> dict:
    """The calibration file in force for `params` (its keys), or {} without one."""
    if params.calibration_file is None:
        return {}
    from pegbot.models.toml_table import read_toml

    return {k: v for k, v in read_toml(params.calibration_file).items() if k != META_TABLE}


def write_calibration(path: Path | str, tables: dict, meta: dict) -> Path:
    """Write calibration.toml at `path` (its folder made) atomically: the header,
    `[calibration]` with `meta` and the overlay `tables`. A reader sees the old file or
    the new one, never a part."""
    import tomli_w

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    body = tomli_w.dumps({META_TABLE: _plain(meta), **_plain(tables)})
    header = (
        "# pegbot calibration: an overlay of robot.toml (pegbot.models.calibration).\n"
        "# Units: rad, m, us (pulses, commanded). Written by `pegbot calibrate`.\n\n"
    )
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(header + body)
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def update_calibration(path: Path | str, tables: dict, meta: dict, params, into_file: bool = True) -> Path:
    """Merge `tables` (what one calibration measured) into the calibration at `path` and
    write it atomically: the file's other keys stay (another servo's two points, the
    camera's intrinsics). Where `path` holds no file yet (or `into_file` is False), the new
    file starts from the calibration in force for `params`. The meta table records this calibration's run. A
    merged calibration that would not load (a ParameterError naming the key) is not
    written: the file stays as it was."""
    from pegbot.models.params import calibrated_params
    from pegbot.models.toml_table import read_toml

    path = Path(path)
    if into_file and path.is_file():
        existing = {k: v for k, v in read_toml(path).items() if k != META_TABLE}
    else:
        existing = current_overlay(params)
    merged = merge_overlays(existing, tables)
    calibrated_params(params.as_built, merged, path)
    return write_calibration(path, merged, meta)


def _plain(value):
    if isinstance(value, dict):
        return {str(k): _plain(v) for k, v in value.items() if v is not None}
    if isinstance(value, (list, tuple, np.ndarray)):
        return [_plain(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    return value


__all__ = [
    "CALIBRATION_ENV",
    "X_CC_error",
    "arm_overlay",
    "current_overlay",
    "default_write_path",
    "check_calibration_for",
    "robot_calibration_file",
    "legacy_calibration_file",
    "update_calibration",
    "config_dir",
    "default_calibration_path",
    "merge_overlays",
    "overlay",
    "rotation_vector_matrix",
    "rotvec_pose",
    "servo_overlay",
    "write_calibration",
]
