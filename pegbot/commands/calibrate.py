"""`pegbot calibrate arm|servo|camera|board|gauge|target`: measuring the robot, and the sheets to
print for it (rad, m, us)."""

from __future__ import annotations

import math
import sys

import numpy as np

from pegbot.commands._common import (
    EXIT_MISSION_FAILED,
    EXIT_OK,
    OUT_HELP,
    add_record_arg,
    add_viz_args,
    calibration_out,
    check_output_file,
    close_tap,
    device_errors,
    emit,
    finite_float,
    load_params,
    load_scenario_arg,
    open_board,
    run_tap,
    write_atomic,
    write_calibration_for,
)
from pegbot.commands.jog import open_jog_station
from pegbot.commands.options import add_command, board_options, json_option, sim_options
from pegbot.commands.printouts import gauge_pdf, image_pdf, target_pdf
from pegbot.exceptions import UsageError
from pegbot.stations import require_calibration

# the views `calibrate arm` takes: fewer do not determine its unknowns; beyond this many a
# greedy choice adds nothing a view (and no parking spot offers many more that see the board)
MIN_VIEWS, MAX_VIEWS = 8, 100


def cmd_calibrate_arm(args) -> int:
    import json

    from pegbot.calibration.procedure import ArmCalibrationConfig, calibrate_arm, sim_calibration_scenario
    from pegbot.models.charuco import load_charuco
    from pegbot.planning.exceptions import CalibrationError

    params = load_params(args)
    require_calibration(params, "arm")
    out = calibration_out(args, params)
    spec = load_charuco(args.board)
    if not MIN_VIEWS <= args.views <= MAX_VIEWS:
        raise UsageError(f"--views must be {MIN_VIEWS} to {MAX_VIEWS} (count), got {args.views}")
    if not 0.02 <= abs(args.travel) <= 0.3:
        raise UsageError(f"--travel must be 0.02-0.3 m in size, got {args.travel}")
    config = ArmCalibrationConfig(views=args.views, travel_m=args.travel, seed=args.seed)
    tap = run_tap(args, params)
    log = None
    if tap is not None:
        from pegbot.runlog import RunLog

        log = RunLog()
        tap.listen(log=log)
    station, closer = _station(args, params, spec, sim_calibration_scenario, tap)
    try:
        run = calibrate_arm(station, params, spec, config, log=log)
    except CalibrationError as e:
        station.halt()
        if args.json:
            print(json.dumps(e.to_json()))
        print(f"pegbot calibrate arm: {e}", file=sys.stderr)
        return EXIT_MISSION_FAILED
    finally:
        closer()
        if tap is not None:
            close_tap(tap, "calibrate arm")
    note = write_calibration_for(args, params, out, run.overlay, _arm_meta(args, run.result))
    data = run.result.to_json() | {
        "out": str(out),
        "note": note,
        "peg_sightings": run.peg_sightings,
        "sim_time_s": run.sim_time_s,
    }
    emit(data, args.json, f"wrote {out}: {_arm_text(run.result)}\n{note}" + _poorly(run.result))
    return EXIT_OK


def _arm_meta(args, r) -> dict:
    """What a calibration file says of how `calibrate arm` measured it."""
    return {
        "method": "arm",
        "views": r.views,
        "corners": r.corners,
        "residual_px": r.residual_px,
        "joint_offsets_rad": r.joint_offsets_rad,
        "camera_offset_m": r.camera_offset_m,
        "camera_rotation_rad": r.camera_rotation_rad,
        "oscillator_scale": r.oscillator_scale,
        "servo_play_rad": r.play_rad,
        "std": {k: v for k, v in r.std.items() if k != "car_travel_m"},
        "source": "simulation" if args.sim else str(args.port),
    }


def _arm_text(r) -> str:
    """The arm calibration's figures with their standard deviations (deg, mm, mrad)."""
    deg = np.degrees
    text = (
        f"{r.views} views, {r.residual_px:.2f} px RMS\n"
        f"  joint offsets (deg): {np.round(deg(r.joint_offsets_rad), 3).tolist()} "
        f"+- {np.round(deg(r.std['joint_offsets_rad']), 3).tolist()}\n"
        f"  camera offset (mm): {np.round(1000 * r.camera_offset_m, 2).tolist()} "
        f"+- {np.round(1000 * r.std['camera_offset_m'], 2).tolist()}\n"
        f"  camera rotation (deg): {np.round(deg(r.camera_rotation_rad), 3).tolist()} "
        f"+- {np.round(deg(r.std['camera_rotation_rad']), 3).tolist()}\n"
        f"  PCA9685 oscillator scale: {r.oscillator_scale:.5f}; "
        f"servo play: {1000 * r.play_rad:.2f} mrad"
    )
    return text + "".join(f"\n  held: {name}: {why}" for name, why in r.held.items())


def _poorly(r) -> str:
    if not r.poorly_determined:
        return ""
    return (
        f"\n  poorly determined (standard deviation beyond the goal): {', '.join(r.poorly_determined)}; "
        "take more views (--views) or another --seed"
    )


def _station(args, params, spec, parked, tap=None):
    """The simulated robot parked in front of the ChArUco board (--sim), or the real one;
    with --sim --firmware, the simulated robot driven through the real robot's host code
    (serial link, driver, hardware station) and pegbot-fw under simavr, as `pegbot sim
    --firmware` drives it: the hardware path of `calibrate arm`, on the simulation's clock.
    What it does goes to the RunTap `tap`'s sinks, if given. Returns (station, closer)."""
    from pegbot.stations import open_station

    wrap = None if tap is None else tap.attach
    if args.sim and args.firmware:
        scenario = parked(load_scenario_arg(args.scenario, params))
        handle = open_station(
            params,
            "firmware",
            scenario=scenario,
            charuco=spec,
            timeout_s=args.timeout,
            serial_log=getattr(args, "serial_log", None),
            start=None,
        )
        return _started(handle, params, tap, wrap)
    if args.sim and args.serial_log:
        raise UsageError("--serial-log needs --port or --firmware (the plain simulation has no wire)")
    if args.sim:
        scenario = parked(load_scenario_arg(args.scenario, params))
        handle = open_station(params, "sim", scenario=scenario, charuco=spec, start=None)
        station = handle.station if wrap is None else wrap(handle.station)
        return station, handle.close
    if args.firmware:
        raise UsageError("--firmware needs --sim (the emulated Uno drives the simulated robot)")
    if args.port is None:
        raise UsageError("--port is needed for the real robot (or --sim for the simulated one)")
    from pegbot.commands._common import open_realsense

    camera = open_realsense(params, None, "calibrate arm")
    handle = open_board(args, params, camera=camera, start=None)
    return _started(handle, params, tap, wrap, camera.close)


def _started(handle, params, tap, wrap, *closers):
    """The board's station started (home), its serial lines to the tap first."""
    if tap is not None:
        tap.listen(link=handle.board.link)
    try:
        station = handle.start("home", wrap=wrap)
    except BaseException:
        handle.close()
        raise
    return station, lambda: _park_and_close(station, params, handle.close, *closers)


def _park_and_close(station, params, *closers) -> None:
    """The arm back to its park pose and the car stopped, then `closers` called; a board that
    no longer answers is said on stderr (its watchdog stops the car) and the rest still runs."""
    from pegbot.arm_motion import move_arm
    from pegbot.robot_io.hardware.station import park_pose

    try:
        move_arm(station, params, park_pose(params))
        station.halt()
    except device_errors() as e:
        print(f"pegbot calibrate arm: could not park the arm: {e}", file=sys.stderr)
    finally:
        for close in closers:
            close()


def cmd_calibrate_servo(args) -> int:

    from pegbot.jog import Jogger, interactive
    from pegbot.models.calibration import servo_overlay

    params = load_params(args)
    require_calibration(params, "servo")
    out = calibration_out(args, params)
    if args.name not in params.joint_names:
        raise UsageError(f"no joint {args.name!r}; the joints are {list(params.joint_names)}")
    a, b = args.horn_angles
    if not (0.0 <= a <= math.pi and 0.0 <= b <= math.pi) or abs(a - b) < 0.5:
        raise UsageError(f"--horn-angles must lie in [0, pi] rad and at least 0.5 rad apart, got {a} {b}")
    station, q0, close = open_jog_station(args, params)
    jogger = Jogger(station, params, q0)
    j = jogger.joint_index(args.name)
    jogger.joint = j
    tick_us = params.pca9685.tick_s * 1e6
    pulses: list[float] = []
    angles = (a, b)

    def record(jg) -> bool:
        pulses.append(float(station.command_echo().raw[j] * tick_us))  # what the board was sent
        print(f"recorded {pulses[-1]:.1f} us at horn angle {angles[len(pulses) - 1]:.4f} rad", flush=True)
        if len(pulses) < 2:
            print(f"now bring the horn to {math.degrees(b):.1f} deg on the gauge, Enter", flush=True)
        return len(pulses) < 2

    try:
        jg_prompt = f"bring {args.name}'s horn to {math.degrees(a):.1f} deg on the gauge (+/- move it), Enter"
        interactive(jogger, sys.stdin, sys.stdout, on_enter=record, prompt=jg_prompt)
    finally:
        close()
    if len(pulses) < 2:
        print(
            "pegbot calibrate servo: stopped before both points were recorded; nothing written",
            file=sys.stderr,
        )
        return 1
    if abs(pulses[1] - pulses[0]) < 100.0:
        raise UsageError(
            f"the two points are {abs(pulses[1] - pulses[0]):.1f} us apart; at least 100 us needed"
        )
    meta = {"method": "servo", "joint": args.name, "pulse_us": pulses, "horn_angle_rad": list(angles)}
    note = write_calibration_for(args, params, out, servo_overlay(args.name, pulses, angles), meta)
    emit(
        {
            "out": str(out),
            "joint": args.name,
            "pulse_us": pulses,
            "horn_angle_rad": list(angles),
            "note": note,
        },
        args.json,
        f"wrote {out}: {args.name} {pulses[0]:.1f} us at {a:.4f} rad, "
        f"{pulses[1]:.1f} us at {b:.4f} rad\n{note}",
    )
    return EXIT_OK


def cmd_calibrate_camera(args) -> int:
    """The RealSense's own colour intrinsics into calibration.toml's [camera]."""
    from pegbot.commands._common import open_realsense

    params = load_params(args)
    require_calibration(params, "camera")
    out = calibration_out(args, params)
    camera = open_realsense(params, None, "calibrate camera")
    try:
        device = camera.device
    finally:
        camera.close()
    c = device.color
    tables = {"camera": {k: c[k] for k in ("width", "height", "fx", "fy", "cx", "cy")}}
    note = write_calibration_for(args, params, out, tables, {"method": "camera", **device.to_json()})
    emit(
        {"out": str(out), "note": note, **device.to_json()},
        args.json,
        f"wrote {out}: colour fx {c['fx']:.3f} fy {c['fy']:.3f} "
        f"cx {c['cx']:.3f} cy {c['cy']:.3f} px ({c['width']}x{c['height']})\n{note}",
    )
    return EXIT_OK


def cmd_calibrate_board(args) -> int:
    from pegbot.models.charuco import load_charuco

    out = check_output_file(args.out, "board sheet", (".pdf",))
    spec = load_charuco(args.board)
    w, h = spec.size_m
    margin = 0.01
    image_pdf(
        out,
        spec.image(px_per_m=20000, margin_m=margin),
        w + 2 * margin,
        h + 2 * margin,
        f"pegbot ChArUco {spec.squares_x}x{spec.squares_y}, square {1000 * spec.square_m:g} mm, "
        f"marker {1000 * spec.marker_m:g} mm, {spec.dictionary}: print at 100 %, check a square",
    )
    emit(
        {"out": str(out), "width_m": w, "height_m": h},
        args.json,
        f"wrote {out} ({1000 * w:g} x {1000 * h:g} mm board)",
    )
    return EXIT_OK


def cmd_calibrate_gauge(args) -> int:
    if not 0.02 <= args.radius <= 0.08:
        raise UsageError(f"--radius must be 0.02-0.08 m to fit an A4 page, got {args.radius}")
    out = check_output_file(args.out, "gauge sheet", (".pdf",))
    gauge_pdf(out, args.radius)
    emit(
        {"out": str(out), "radius_m": args.radius},
        args.json,
        f"wrote {out} (angle gauge, radius {1000 * args.radius:g} mm)",
    )
    return EXIT_OK


def cmd_calibrate_target(args) -> int:
    from pegbot.models.board import load_board

    out = check_output_file(args.out, "target sheet", (".pdf",))
    board = load_board(args.board)
    target_pdf(out, board)
    emit(
        {
            "out": str(out),
            "ring_centre_radii_m": list(board.ring_centre_radii_m),
            "ring_width_m": board.ring_width_m,
            "hole_radius_m": board.hole_radius_m,
        },
        args.json,
        f"wrote {out} (rings at {', '.join(f'{1000 * r:g}' for r in board.ring_centre_radii_m)} mm, "
        f"{1000 * board.ring_width_m:g} mm wide; drill the hole {2000 * board.hole_radius_m:g} mm across "
        "at the cross)",
    )
    return EXIT_OK


# A print this far from its file's size is not a printer's scaling but a wrong figure or
# a wrong board (printed over nominal)
PRINT_SCALE_RANGE = (0.8, 1.2)


def cmd_calibrate_print(args) -> int:
    if args.target:
        return _calibrate_target_print(args)
    from pegbot.models.charuco import load_charuco

    spec = load_charuco(args.board)
    out = check_output_file(args.out, "board file", (".toml",))
    if args.outer_mm is not None:
        raise UsageError("--outer-mm is the ring target's figure: give it with --target")
    if args.square_mm is not None:
        if args.sim or args.port or args.firmware:
            raise UsageError("--square-mm is the ruler's figure: give it without --sim or --port")
        scale, how, rms, corners = args.square_mm / 1000.0 / spec.square_m, "ruler", None, None
    else:
        scale, rms, corners = _measured_print(args, spec)
        how = "depth"
    lo, hi = PRINT_SCALE_RANGE
    if not lo <= scale <= hi:
        raise UsageError(
            f"the board measures {scale:.4f} times its file's size ({1000 * spec.square_m * scale:.2f} mm "
            f"squares against {1000 * spec.square_m:g} mm): outside {lo}-{hi}; check the figure and the board"
        )
    printed = spec.printed_at(scale)
    note = (
        f"pegbot calibrate print: the board as printed, measured by {how}: {scale:.4f} times its file's\n"
        f"size (square {1000 * printed.square_m:.3f} mm). Give it to `pegbot calibrate arm --board`."
    )
    write_atomic(out, lambda tmp: tmp.write_text(printed.to_toml(note)))
    data = {
        "out": str(out),
        "scale": scale,
        "square_m": printed.square_m,
        "marker_m": printed.marker_m,
        "measured_by": how,
        "rms_m": rms,
        "corners": corners,
    }
    square_mm = 1000 * printed.square_m
    text = f"wrote {out}: the board printed at {100 * scale:.2f}% (square {square_mm:.3f} mm, by {how})"
    emit(data, args.json, text)
    return EXIT_OK


def _view_from_home(args, params, charuco, parked, what: str, ruler: str):
    """One colour and depth frame from the home pose, the station (`_station`) closed after:
    (colour, depth in m); a UsageError naming the ruler's option where there is no depth."""
    station, closer = _station(args, params, charuco, parked)
    try:
        station.command_servos(params.home_q)
        station.wait(1.0)
        frame = station.read_frame()
        color, depth_m = frame.color, frame.depth_m  # read while the station is open
    finally:
        closer()
    if depth_m is None:
        raise UsageError(f"this camera gives no depth: measure {what} with a ruler ({ruler})")
    return color, depth_m


def _calibrate_target_print(args) -> int:
    """`calibrate print --target`: the three rings' print, by depth or a ruler."""
    from pegbot.models.board import load_board

    board = load_board(args.board)
    out = check_output_file(args.out, "board file", (".toml",))
    if args.square_mm is not None:
        raise UsageError("--square-mm is the ChArUco board's figure; the rings' is --outer-mm")
    outer_m = board.ring_centre_radii_m[-1] + board.ring_width_m / 2
    if args.outer_mm is not None:
        if args.sim or args.port or args.firmware:
            raise UsageError("--outer-mm is the ruler's figure: give it without --sim or --port")
        scale, how, edges = args.outer_mm / 1000.0 / (2 * outer_m), "ruler", None
    else:
        scale, edges = _measured_rings(args, board)
        how = "depth"
    lo, hi = PRINT_SCALE_RANGE
    if not lo <= scale <= hi:
        raise UsageError(
            f"the rings measure {scale:.4f} times their file's size ({2000 * outer_m * scale:.2f} mm "
            f"across the outer ring against {2000 * outer_m:g} mm): outside {lo}-{hi}; check the figure "
            "and the print"
        )
    printed = board.printed_at(scale)
    note = (
        f"pegbot calibrate print --target: the rings as printed, measured by {how}: {scale:.4f} times\n"
        "their file's size (the hole is drilled: as drawn). Give it to commands' --board."
    )
    write_atomic(out, lambda tmp: tmp.write_text(printed.to_toml(note)))
    data = {
        "out": str(out),
        "scale": scale,
        "ring_centre_radii_m": list(printed.ring_centre_radii_m),
        "ring_width_m": printed.ring_width_m,
        "measured_by": how,
        "edges": edges,
    }
    emit(data, args.json, f"wrote {out}: the rings printed at {100 * scale:.2f}% (by {how})")
    return EXIT_OK


def _measured_rings(args, board) -> tuple[float, int]:
    """The rings' print scale from one depth view at the home pose (the simulated robot with
    the target abreast of its yaw axis, or the real one): (scale, edges used)."""
    from dataclasses import replace

    from pegbot.mission.sighting import peg_region_of
    from pegbot.perception.geometry import estimate_hole, ring_print_scale
    from pegbot.perception.peg import peg_ignore_mask
    from pegbot.perception.target import TargetDetector

    params = load_params(args)

    def abreast(scenario):
        return replace(scenario, target=replace(scenario.target, x=0.0, present=True))

    color, depth_m = _view_from_home(args, params, None, abreast, "the outer ring", "--outer-mm")
    intr = params.camera.intrinsics
    ignore = peg_ignore_mask(color, region=peg_region_of(params))
    det = TargetDetector().detect(color, ignore)
    hole = estimate_hole(det.target, depth_m, intr, ignore) if det.found else None
    found = None if hole is None else ring_print_scale(det.target, hole, intr, board)
    if found is None:
        raise UsageError(
            "the target is not in view from the home pose with depth on it: stand the car with the "
            "target abreast of the arm, 0.25 m to its side, or measure the outer ring (--outer-mm)"
        )
    return found


def _measured_print(args, spec) -> tuple[float, float, int]:
    """The board's print scale from one depth view at the home pose (the simulated robot
    parked before it, or the real one): (scale, the fit's RMS in m, corners used)."""
    from pegbot.calibration.procedure import sim_calibration_scenario
    from pegbot.perception.charuco import MIN_SCALE_CORNERS, CharucoFinder, printed_scale

    params = load_params(args)
    color, depth_m = _view_from_home(args, params, spec, sim_calibration_scenario, "a square", "--square-mm")
    view = CharucoFinder(spec).find(color)
    found = None if view is None else printed_scale(view, depth_m, params.camera.intrinsics, spec)
    if found is None:
        seen = 0 if view is None else len(view)
        raise UsageError(
            f"the board is not in view from the home pose ({seen} corners, {MIN_SCALE_CORNERS} with depth "
            "needed): stand the car before it as for `calibrate arm`, or measure a square (--square-mm)"
        )
    return found.scale, found.rms_m, found.corners


def register(sub) -> None:
    p = sub.add_parser(
        "calibrate", help="measure the robot: the arm and camera, the board and gauge to print"
    )
    cal = p.add_subparsers(dest="what", required=True, metavar="WHAT")
    _register_arm(cal)
    _register_servo(cal)
    c = add_command(
        cal,
        "camera",
        cmd_calibrate_camera,
        "the RealSense's own intrinsics (px) into calibration.toml",
        json_option(),
    )
    c.add_argument("--out", metavar="FILE.toml", help=OUT_HELP)
    _register_sheets(cal)
    m = add_command(
        cal,
        "print",
        cmd_calibrate_print,
        "measure how large the ChArUco board came out of the printer (one depth view, or a ruler's "
        "figure) and write its charuco.toml for `calibrate arm --board`",
        sim_options(),
        board_options(),
        json_option(),
    )
    m.add_argument("--firmware", action="store_true", help="with --sim: through pegbot-fw under simavr")
    m.add_argument(
        "--target",
        action="store_true",
        help="the three-ring target instead (its board file; --board then names that, --outer-mm its figure)",
    )
    m.add_argument(
        "--outer-mm",
        type=finite_float,
        help="with --target: the outer ring's outer diameter, by a ruler (mm)",
    )
    m.add_argument(
        "--board",
        metavar="CHARUCO.toml",
        help="the board's file as printed from (default: the packaged one; m)",
    )
    m.add_argument(
        "--square-mm", type=finite_float, help="a square's side as a ruler measures it on the print (mm)"
    )
    m.add_argument(
        "--out", required=True, metavar="FILE.toml", help="where to write the printed board's file"
    )


def _register_arm(cal) -> None:
    a = add_command(
        cal,
        "arm",
        cmd_calibrate_arm,
        "kinematic and hand-eye calibration from views of a ChArUco board (writes calibration.toml)",
        sim_options(),
        board_options(),
        json_option(),
    )
    a.add_argument(
        "--firmware",
        action="store_true",
        help="with --sim: through the real robot's host code and pegbot-fw under simavr (firmware "
        "in the loop, on the simulation's clock; needs the firmware toolchain and libsimavr)",
    )
    add_record_arg(a, "the calibration's views")
    add_viz_args(a)
    a.add_argument("--board", metavar="CHARUCO.toml", help="the ChArUco board (default: the packaged one; m)")
    a.add_argument("--views", type=int, default=20, help=f"views to take (count, {MIN_VIEWS} to {MAX_VIEWS})")
    a.add_argument(
        "--travel", type=finite_float, default=0.08, help="the car's travel between its two stops (m)"
    )
    a.add_argument("--seed", type=int, default=0, help="seed of the candidate poses (integer)")
    a.add_argument("--out", metavar="FILE.toml", help=OUT_HELP)


def _register_servo(cal) -> None:
    p = add_command(
        cal,
        "servo",
        cmd_calibrate_servo,
        "two-point pulse calibration of one servo against the printed gauge (writes calibration.toml)",
        sim_options(),
        board_options(),
        json_option(),
    )
    p.add_argument("name", help="the joint (yaw, shoulder, elbow, wrist)")
    p.add_argument(
        "--horn-angles",
        nargs=2,
        type=finite_float,
        default=(math.pi / 4, 3 * math.pi / 4),
        metavar=("A", "B"),
        help="the two gauge angles the horn is brought to (rad; default 45 and 135 deg)",
    )
    p.add_argument("--out", metavar="FILE.toml", help=OUT_HELP)


def _register_sheets(cal) -> None:
    b = add_command(
        cal, "board", cmd_calibrate_board, "write the ChArUco board to print (PDF, true size)", json_option()
    )
    b.add_argument("--board", metavar="CHARUCO.toml", help="the ChArUco board (default: the packaged one; m)")
    b.add_argument("--out", required=True, metavar="FILE.pdf", help="where to write it")
    g = add_command(
        cal,
        "gauge",
        cmd_calibrate_gauge,
        "write a printable angle gauge for the servo horns (PDF)",
        json_option(),
    )
    g.add_argument("--out", required=True, metavar="FILE.pdf", help="where to write it")
    g.add_argument("--radius", type=finite_float, default=0.06, help="the gauge's radius (m)")
    t = add_command(
        cal,
        "target",
        cmd_calibrate_target,
        "write the three-ring target to print at true size (PDF)",
        json_option(),
    )
    t.add_argument("--out", required=True, metavar="FILE.pdf", help="where to write it")
    t.add_argument(
        "--board", metavar="BOARD.toml", help="the board and its rings (m; default: the packaged one)"
    )
