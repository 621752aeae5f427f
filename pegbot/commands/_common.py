"""What every `pegbot` subcommand shares: exit statuses, output, argument types."""

from __future__ import annotations

import argparse
import json
import math
from collections.abc import Sequence

import numpy as np

from pegbot.models import load_robot_params
from pegbot.models.exceptions import EXIT_DEVICE, EXIT_FAILED, EXIT_UNREACHABLE, EXIT_USAGE  # noqa: F401
from pegbot.planning.kinematics import ArmKinematics

EXIT_OK = 0
EXIT_MISSION_FAILED = EXIT_FAILED  # sim, run, demo: the mission ended without inserting the peg


def emit(data: dict, as_json: bool, text: str) -> None:
    print(json.dumps(data) if as_json else text)


def angles(values: Sequence[float], degrees: bool) -> np.ndarray:
    q = np.array(values, dtype=float)
    return np.radians(q) if degrees else q


# the commands that drive the real robot: they never read a calibration made in simulation
DRIVES_ROBOT = ("run", "execute", "jog", "park", "drive")


def resolve_robot(args) -> None:
    """--robot NAME made the robot.toml it names (`args.params`); --robot with --params is a
    UsageError (one robot a command)."""
    from pegbot.exceptions import UsageError
    from pegbot.models.robot_folders import robot_file

    name = getattr(args, "robot", None)
    if name is None:
        return
    if getattr(args, "params", None) is not None:
        raise UsageError(f"--robot {name} and --params {args.params}: give one of them")
    args.params = str(robot_file(name))


def calibration_use(args) -> str:
    """Whose calibration a command reads by default: "sim" (the simulator's: `sim`, `demo`,
    `eval`, `render`, `calibrate ... --sim`), "robot" (a command that drives the real robot,
    `DRIVES_ROBOT` and `calibrate` on it: never one made in simulation), else "model" (the
    real robot's, for commands that only compute: `plan`, `ik`, `model`, ...)."""
    command = getattr(args, "command", None)
    if command == "calibrate":
        if getattr(args, "sim", False):
            return "sim"
        return "robot" if getattr(args, "what", None) in ("arm", "servo") else "model"
    if command in ("sim", "demo", "eval", "render"):
        return "sim"
    return "robot" if command in DRIVES_ROBOT else "model"


def calibration_path(args, robot=None):
    """The calibration file in force for `robot` (its RobotParams as drawn; default:
    --params'), and a line to say of it (None): --calibration ("none": none), else the
    robot's default (pegbot.models.calibration) when a file is there; a calibration of
    another robot, or made in simulation for a command that drives the robot, is a
    CalibrationMismatchError. `calibrate ... --sim` reads none unless --calibration names
    one: every simulated robot is drawn anew."""
    from pathlib import Path

    from pegbot.models.calibration import check_calibration_for, default_calibration_path
    from pegbot.models.params import DEFAULT_PARAMS_FILE

    robot = robot or load_robot_params(args.params)
    use = calibration_use(args)
    packaged = Path(robot.file).resolve() == DEFAULT_PARAMS_FILE.resolve()
    given = getattr(args, "calibration", None)
    note = None
    if given is not None:
        path = None if given.lower() == "none" else Path(given)
    elif getattr(args, "command", None) == "calibrate" and use == "sim":
        path = None
    else:
        path, note = default_calibration_path(robot.name, calibration_id(args), use == "sim", packaged)
    if path is not None and path.is_file():
        check_calibration_for(path, robot.name, use == "robot")
    return path, note


def calibration_id(args) -> str:
    """--id (which of the robot's calibrations; default "default"), a name a file can take."""
    from pegbot.exceptions import UsageError
    from pegbot.models.calibration import DEFAULT_ID
    from pegbot.models.exceptions import ParameterError
    from pegbot.models.params import check_robot_name

    ident = getattr(args, "id", None)
    if ident is None:
        return DEFAULT_ID
    try:
        return check_robot_name(ident, "--id", "id")
    except ParameterError:
        raise UsageError(
            f"--id {ident!r} cannot name a calibration: use letters, digits, '_', '-' or '.'"
        ) from None


def load_params(args):
    """robot.toml (--params) with the calibration in force laid over it (`calibration_path`;
    its line, when it has one, said on stderr)."""

    from pegbot.robot_io.parts import robot_parts

    robot = load_robot_params(args.params)
    robot_parts(robot)  # every part's kind known: an unknown one is refused before any work
    need = getattr(args, "needs", None)
    if need == "sim-or-driver":
        need = "simulated" if getattr(args, "sim", False) else "driver"
    if need is not None:  # what the command drives, there before any work
        from pegbot.stations import require_parts

        require_parts(robot, need)
    path, note = calibration_path(args, robot)
    if note:
        from pegbot.logs import note as say

        say(getattr(args, "command", ""), note)
    from pegbot.models.params import with_calibration

    return robot if path is None else with_calibration(robot, path)


def calibration_line(params) -> str:
    """What a run says of its calibration: the file in force, or that there is none."""
    if params.calibration_file is None:
        return (
            f"calibration: none ({params.name} as drawn in robot.toml; pegbot calibrate servo|arm|camera "
            "writes one, docs/calibration.md)"
        )
    narrowed = f"; servo reach narrows {', '.join(params.servo_narrowed)}" if params.servo_narrowed else ""
    return f"calibration: {params.calibration_file}, {params.name}'s{narrowed} (pegbot model says how)"


def arm_kinematics(args) -> ArmKinematics:
    return ArmKinematics.from_params(load_params(args))


def finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"must be finite, got {text!r}")
    return value


def bounded_float(low: float, high: float, unit: str, *, open_low: bool = False, hint: str = ""):
    """An argparse type: a finite number in [low, high] (or (low, high] with `open_low`),
    in `unit`; outside it, a one-line usage error that says the range and the unit (and
    `hint`, e.g. "metres?")."""

    def parse(text: str) -> float:
        value = finite_float(text)
        if value > high or value < low or (open_low and value == low):
            left = "(" if open_low else "["
            more = f" ({hint})" if hint else ""
            raise argparse.ArgumentTypeError(f"must be in {left}{low:g}, {high:g}] {unit}, got {text}{more}")
        return value

    parse.__name__ = f"number in {unit}"
    return parse


# a serial reply's wait: above 0 (0 would spin on the port), at most 10 s
reply_timeout = bounded_float(0.0, 10.0, "s", open_low=True)
# no target of this arm lies further than this from its base (m)
MAX_TARGET_M = 10.0
# joint angles beyond this are not angles of this arm in rad (degrees given as rad?)
MAX_ANGLE_RAD = 4 * math.pi


def check_point_m(name: str, p) -> None:
    """Refuse a point (m) further than MAX_TARGET_M from the base: a unit mistake."""
    d = float(np.max(np.abs(np.asarray(p, dtype=float))))
    if d > MAX_TARGET_M:
        from pegbot.exceptions import UsageError

        raise UsageError(
            f"{name} lies {d:g} m from the arm's base along one axis, beyond any target "
            f"({MAX_TARGET_M:g} m): metres?"
        )


def check_angles_rad(name: str, q) -> None:
    """Refuse joint angles (rad) beyond MAX_ANGLE_RAD: degrees given without --degrees?"""
    q = np.asarray(q, dtype=float)
    if np.any(np.abs(q) > MAX_ANGLE_RAD):
        from pegbot.exceptions import UsageError

        raise UsageError(
            f"{name} {q.tolist()} rad: beyond +-{MAX_ANGLE_RAD:.2f} rad, no joint's angle "
            "(degrees? add --degrees)"
        )


def load_scenario_arg(path, params=None):
    """The scenario at `path` (None: the built-in one), its board where `params`' robot's
    task puts it by default."""
    from pegbot.models.scenario import load_scenario

    return load_scenario(path, None if params is None else params.task)


def open_board(args, params, **options):
    """`open_station("hardware")` on --port, with --timeout (s) and --serial-log where the
    command has one; `options` as open_station takes them (start, camera, live)."""
    from pegbot.stations import open_station

    return open_station(
        params,
        "hardware",
        port=args.port,
        timeout_s=args.timeout,
        serial_log=getattr(args, "serial_log", None),
        **options,
    )


def device_errors():
    from pegbot.robot_io.exceptions import RobotIOError

    return RobotIOError


def open_realsense(params, log=None, command: str = "run", record_to=None, playback=None):
    """The RealSense at robot.toml's colour size and depth profile (its raw streams also
    recorded to `record_to`), or the RealSense recording `playback` played back; what the
    device says of its intrinsics and extrinsic goes to `log` (event "camera_device"), and
    where it differs from robot.toml a warning says so (`pegbot calibrate camera` writes the
    device's intrinsics into calibration.toml)."""

    from pegbot.exceptions import DeviceError, UsageError
    from pegbot.perception.exceptions import CameraUnavailableError, PerceptionError
    from pegbot.perception.sources import RealSenseSource

    intr = params.camera.intrinsics
    try:
        camera = RealSenseSource(
            intr.width,
            intr.height,
            round(params.camera.frame_rate_hz),
            depth_size=params.camera.depth.size,
            record_to=record_to,
            playback=playback,
        )
    except CameraUnavailableError as e:
        raise DeviceError(str(e)) from None
    except PerceptionError as e:
        raise UsageError(str(e)) from None
    problems = camera.device.mismatches(intr, params.camera.depth.size)
    if log is not None:
        log.write("camera_device", **camera.device.to_json(), mismatches=problems)
    from pegbot.logs import note

    for p in problems:
        note(command, f"the camera reports {p}; run pegbot calibrate camera")
    return camera


OUT_HELP = (
    "where to write the calibration, merged into what the file holds (default: the file the "
    "commands read: --calibration, else $PEGBOT_CALIBRATION, else the robot's own "
    "~/.config/pegbot/calibration/ROBOT/ID.toml, or with --sim its sim/ID.toml)"
)


def _probe_folder(folder, what: str, target) -> None:
    """UsageError unless a file can be created in the existing `folder` (tried: a file made
    and removed there, so a read-only mount, /proc or a full disk is found before the work)."""
    import os
    import tempfile

    from pegbot.exceptions import UsageError

    if not folder.is_dir():
        raise UsageError(f"cannot write the {what} {target}: {folder} is not a folder")
    try:
        fd, probe = tempfile.mkstemp(prefix=".pegbot-probe-", dir=folder)
    except OSError as e:
        raise UsageError(
            f"cannot write the {what} {target}: no file can be made in {folder} ({e.strerror or e})"
        ) from None
    os.close(fd)
    os.unlink(probe)


def _nearest_existing(path):
    for folder in (path, *path.parents):
        if folder.exists():
            return folder
    return path.anchor


def check_output_file(path, what: str = "output", suffixes: tuple[str, ...] = ()):
    """`path` as a Path if a file can be written there, checked before the work starts:
    not a folder, a FIFO or a device, its folder (made when missing) not a file, a file
    creatable in it, and ending in one of `suffixes` when given; else a UsageError naming it."""
    import os
    from pathlib import Path

    from pegbot.exceptions import UsageError

    path = Path(path)
    if path.is_dir():
        raise UsageError(f"the {what} {path} is a folder; name a file in it")
    if path.exists() and not path.is_file():
        raise UsageError(f"the {what} {path} is not a regular file (a pipe or a device?); name a file")
    if suffixes and path.suffix.lower() not in suffixes:
        raise UsageError(f"the {what} {path} must end in {' or '.join(suffixes)}")
    _probe_folder(_nearest_existing(path.parent), what, path)
    if path.exists() and not os.access(path, os.W_OK):
        raise UsageError(f"cannot write the {what} {path}: it is read-only")
    return path


def check_output_dir(path, what: str = "output folder"):
    """`path` as a Path if a folder can be made or written there, checked before the work
    starts: not a file, no file on the way to it, a file creatable in it; else a UsageError
    naming it."""
    from pathlib import Path

    from pegbot.exceptions import UsageError

    path = Path(path)
    folder = _nearest_existing(path)
    if folder == path and not path.is_dir():
        raise UsageError(f"the {what} {path} is a file; name a folder")
    if not Path(folder).is_dir():
        raise UsageError(f"cannot make the {what} {path}: {folder} is not a folder")
    _probe_folder(Path(folder), what, path)
    return path


def check_renderer_env() -> None:
    """$PEGBOT_RENDERER names a render engine (gl, vtk, auto) or is unset: checked before any
    command starts (a misspelt name is the user's input, exit 2)."""
    import os

    from pegbot.exceptions import UsageError
    from pegbot.robot_io.sim.render import ENV, RENDERERS

    asked = os.environ.get(ENV, "auto").strip().lower() or "auto"
    if asked not in (*RENDERERS, "auto"):
        raise UsageError(
            f"{ENV}={os.environ[ENV]!r} is not a render engine: give one of {', '.join(RENDERERS)}, auto "
            "(unset: auto)"
        )


def check_log_outputs(args) -> None:
    """The run and serial logs a command was given (--log, --serial-log), checked before
    it starts."""
    for attr, what in (("log", "log"), ("serial_log", "serial log")):
        value = getattr(args, attr, None)
        if value:
            check_output_file(value, what)


def calibration_out(args, params):
    """Where `pegbot calibrate` writes for `params`' robot, checked before the calibration
    runs: --out, else the --calibration named, else the robot's default
    (`default_write_path`: made in simulation, its `sim/` file); None with
    `--calibration none` and no --out (nothing written). A file that holds a calibration
    made the other way (in simulation, or on the robot) or for another robot is refused:
    the two never mix."""
    from pegbot.exceptions import UsageError
    from pegbot.models.calibration import calibration_meta, default_write_path, made_in_simulation

    simulated = calibration_use(args) == "sim"
    given = getattr(args, "out", None)
    named = getattr(args, "calibration", None)
    if given is None:
        if named is not None and named.lower() == "none":
            return None
        given = (
            named if named is not None else default_write_path(params.name, calibration_id(args), simulated)
        )
    out = check_output_file(given, "calibration", (".toml",))
    if out.exists():
        meta = calibration_meta(out)  # the file the result is merged into must read, before any view
        made_for = meta.get("robot")
        if made_for is not None and made_for != params.name:
            raise UsageError(
                f"{out} holds a calibration of robot {made_for!r}, not {params.name!r}: name another --out"
            )
        if meta and made_in_simulation(meta) != simulated:
            made = (
                "in simulation"
                if made_in_simulation(meta)
                else f"on the robot ({meta.get('source', 'a port')})"
            )
            raise UsageError(
                f"{out} holds a calibration made {made}: a calibration made "
                f"{'in simulation' if simulated else 'on the robot'} is not merged into it; "
                "name another --out"
            )
    return out


def write_calibration_for(args, params, out, tables: dict, meta: dict) -> str:
    """Merge what a calibration measured into `out` (atomically; its `[calibration]` names
    the robot, the id and, made in simulation, source "simulation") and say where it went
    and which commands read it: the line to print after "wrote ...". An arm calibration
    made in simulation lays over the calibration read (none by default), not over what
    `out` held: each simulated robot is drawn anew (a servo's two points, which depend on
    no other key, join the file's). `out` None: nothing written."""
    from pegbot.exceptions import UsageError
    from pegbot.models.calibration import SIMULATION, update_calibration

    simulated = calibration_use(args) == "sim"
    if out is None:
        return (
            "nothing written (--calibration none reads none and writes nothing): pass --out FILE to keep it"
        )
    meta = {**meta, "robot": params.name, "id": calibration_id(args)}
    if simulated:
        meta["source"] = SIMULATION
    try:
        update_calibration(
            out, tables, meta, params, into_file=not simulated or meta.get("method") == "servo"
        )
    except OSError as e:
        raise UsageError(f"cannot write {out}: {e.strerror or e}") from None
    from pegbot.models.exceptions import CalibrationMismatchError

    readers = "pegbot sim, demo and eval" if simulated else "every pegbot command"
    reader = argparse_copy(args, command="sim" if simulated else "run", calibration=None, out=None)
    try:  # what the readers take without --calibration
        in_force, _ = calibration_path(reader, params.as_built)
    except CalibrationMismatchError:
        in_force = None
    if in_force is not None and in_force.resolve() == out.resolve():
        return f"{out} is {params.name}'s calibration in force: {readers} read it"
    return (
        f"{out} is not {params.name}'s calibration in force ({in_force or 'none'}): pass --calibration {out} "
        f"or set PEGBOT_CALIBRATION={out}"
    )


def argparse_copy(args, **changes):
    """A copy of the argparse namespace `args` with `changes`."""
    import argparse

    return argparse.Namespace(**{**vars(args), **changes})


def write_atomic(path, write) -> None:
    """Write the file at `path` whole or not at all: `write(tmp)` writes a temporary file
    beside it (same suffix, so a plot's format is kept), then it replaces `path`; an
    OSError is a UsageError naming the file."""
    import os
    from pathlib import Path

    from pegbot.exceptions import UsageError

    path = Path(path)
    tmp = path.with_name(f".{path.stem}.{os.getpid()}.tmp{path.suffix}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write(tmp)
        os.replace(tmp, path)
    except OSError as e:
        raise UsageError(f"cannot write {path}: {e.strerror or e}") from None
    finally:
        tmp.unlink(missing_ok=True)


def record_arg(args, flag: str = "--record"):
    """The --record path (checked: an .mcap file that can be written; the record extra
    installed) or None."""
    path = getattr(args, "record", None)
    if path is None:
        return None
    from pegbot.recording.writer import require_record_extra

    require_record_extra(flag)
    return check_output_file(path, "recording", (".mcap",))


def add_record_arg(p, what: str = "the run") -> None:
    p.add_argument(
        "--record",
        metavar="RUN.mcap",
        help=f"record {what} into one MCAP file (ROS 2 types: camera, depth in mm, joints in rad, "
        "PCA9685 counts, /tf, the URDF, detections, the run log and serial lines; needs pegbot[record])",
    )


def add_viz_args(p) -> None:
    p.add_argument(
        "--viz",
        action="store_true",
        help="show the run in the Rerun viewer (spawned): the arm, the camera with its images, the "
        "detections, the joints commanded and echoed (rad); needs pegbot[viz]",
    )
    p.add_argument("--viz-save", metavar="RUN.rrd", help="write what --viz shows to an .rrd file instead")


def check_tap_outputs(args, with_record: bool = True):
    """--record (when `with_record`), --viz and --viz-save checked before the run: the
    extras installed, the files writable. Returns (record path or None, viz, save path or
    None); nothing is opened."""
    record = record_arg(args) if with_record else None
    viz, save = getattr(args, "viz", False), getattr(args, "viz_save", None)
    if viz and save:
        from pegbot.exceptions import UsageError

        raise UsageError("--viz shows the run, --viz-save writes it: give one")
    if viz or save:
        from pegbot.recording.rerun_view import require_viz_extra

        require_viz_extra("--viz-save" if save else "--viz")
        if save:
            save = check_output_file(save, "viewer recording", (".rrd",))
    return record, viz, save


def run_tap(args, params, with_record: bool = True):
    """The run's RunTap from --record (when `with_record`), --viz and --viz-save (None
    without any), each checked (`check_tap_outputs`) and then opened: open it once every
    other input is checked, so that a refused run leaves no file."""
    record, viz, save = check_tap_outputs(args, with_record)
    if record is None and not (viz or save):
        return None
    from pegbot.recording.tap import RunRecorder, RunTap

    sinks = []
    if record is not None:
        sinks.append(RunRecorder(record, params))
    if viz or save:
        from pegbot.recording.rerun_view import RerunView

        sinks.append(RerunView(params, save))
    return RunTap(params, sinks)


def close_tap(tap, command: str) -> None:
    """Close the run's recorder and viewer, saying on stderr what each wrote."""
    import sys

    for sink in tap.sinks:
        path = sink.close()
        if path is not None:
            print(f"pegbot {command}: wrote {sink.frames} frames to {path}", file=sys.stderr)


def check_scenario_reach(params, scenario, placements=None):
    """UsageError naming the board placement and the planner's reason where this arm cannot
    plan the scenario's insertion (or, given, any of `placements`: (lateral m, height m,
    yaw rad)) with the car stopped where the hole's axis crosses the yaw axis; else the
    VerifiedPlanner it planned with, for the run to use."""
    from pegbot.exceptions import UsageError
    from pegbot.planning.planner import VerifiedPlanner
    from pegbot.planning.workspace import out_of_reach

    planner = VerifiedPlanner(params)
    if placements is None:
        if not scenario.target.present:
            return planner
        t = scenario.target
        placements = [(t.lateral, t.height, t.yaw)]
    failed = out_of_reach(planner, placements, float(params.p_CarB[2]))
    if failed:
        (lat, h, yaw), e = failed[0]
        raise UsageError(
            f"the board {lat:g} m from the path with the hole {h:g} m high, turned {yaw:g} rad, is out of "
            f"this arm's reach ({params.file}): {e}. Move the board, or size the arm with pegbot design"
        )
    return planner


def check_servo_name(name: str | None, params) -> None:
    """UsageError unless `name` (None: robot.toml's) is the servo robot.toml has figures for."""
    from pegbot.exceptions import UsageError

    if name is not None and name != params.servo.model:
        raise UsageError(
            f"--servo {name}: the servos pegbot has figures for are {params.servo.model} (robot.toml "
            "[servo]); for another, edit [servo] in a robot.toml and pass it with --params"
        )


def require_port(args) -> None:
    """--port given, else a UsageError saying where one comes from."""
    from pegbot.exceptions import UsageError

    if getattr(args, "port", None) is None:
        raise UsageError(
            "--port is needed: the board's serial port (/dev/ttyACM0, say; "
            "`pegbot emulate` prints an emulated one)"
        )
