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

Where a command looks for the file when `--calibration` is not given:
`$PEGBOT_CALIBRATION` when set (an empty value: none), else
`$XDG_CONFIG_HOME/pegbot/calibration.toml` (`~/.config/pegbot/calibration.toml`), when
that file exists.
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


def user_calibration_file() -> Path:
    """The user's calibration file: `$XDG_CONFIG_HOME/pegbot/calibration.toml`
    (`~/.config/pegbot/calibration.toml`), whether it exists or not."""
    base = os.environ.get("XDG_CONFIG_HOME") or str(Path.home() / ".config")
    return Path(base) / "pegbot" / "calibration.toml"


def default_calibration_path() -> Path | None:
    """The calibration file a command reads without `--calibration`, or None (see the
    module's docstring for the order)."""
    env = os.environ.get(CALIBRATION_ENV)
    if env is not None:
        return Path(env) if env.strip() else None
    path = user_calibration_file()
    return path if path.is_file() else None


def default_write_path() -> Path:
    """Where `pegbot calibrate` writes without `--out` or `--calibration`: the file the
    commands will then read, `$PEGBOT_CALIBRATION` when set and not empty, else the
    user's calibration file."""
    env = os.environ.get(CALIBRATION_ENV)
    return Path(env) if env and env.strip() else user_calibration_file()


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
    """The rotations (..., 3, 3) of rotation vectors `r` (..., 3) rad: axis times angle
    (Rodrigues)."""
    r = np.asarray(r, dtype=float)
    th = np.linalg.norm(r, axis=-1)[..., None, None]
    K = np.zeros(r.shape[:-1] + (3, 3))
    K[..., 0, 1], K[..., 0, 2], K[..., 1, 2] = -r[..., 2], r[..., 1], -r[..., 0]
    K[..., 1, 0], K[..., 2, 0], K[..., 2, 1] = r[..., 2], -r[..., 1], r[..., 0]
    small = th < 1e-12
    ths = np.where(small, 1.0, th)
    A = np.where(small, 1.0, np.sin(ths) / ths)
    B = np.where(small, 0.5, (1 - np.cos(ths)) / ths**2)
    return np.eye(3) + A * K + B * K @ K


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


def update_calibration(path: Path | str, tables: dict, meta: dict, params) -> Path:
    """Merge `tables` (what one calibration measured) into the calibration at `path` and
    write it atomically: the file's other keys stay (another servo's two points, the
    camera's intrinsics). Where `path` holds no file yet, the new file starts from the
    calibration in force for `params`. The meta table records this calibration's run. A
    merged calibration that would not load (a ParameterError naming the key) is not
    written: the file stays as it was."""
    from pegbot.models.params import calibrated_params
    from pegbot.models.toml_table import read_toml

    path = Path(path)
    if path.is_file():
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
    "update_calibration",
    "user_calibration_file",
    "default_calibration_path",
    "merge_overlays",
    "overlay",
    "rotation_vector_matrix",
    "rotvec_pose",
    "servo_overlay",
    "write_calibration",
]
