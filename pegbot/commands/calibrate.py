"""`pegbot calibrate arm|board|gauge`: measuring the robot (rad, m, us)."""

from __future__ import annotations

import sys
from pathlib import Path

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
    reply_timeout,
    run_tap,
    write_atomic,
    write_calibration_for,
)
from pegbot.exceptions import UsageError

# the views `calibrate arm` takes: fewer do not determine its unknowns; beyond this many a
# greedy choice adds nothing a view (and no parking spot offers many more that see the board)
MIN_VIEWS, MAX_VIEWS = 8, 100


def cmd_calibrate_arm(args) -> int:
    import json

    from pegbot.calibration.procedure import ArmCalibrationConfig, calibrate_arm, sim_calibration_scenario
    from pegbot.models.charuco import load_charuco
    from pegbot.planning.exceptions import CalibrationError

    params = load_params(args)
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
    r = run.result
    meta = {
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
    note = write_calibration_for(args, params, out, run.overlay, meta)
    data = r.to_json() | {
        "out": str(out),
        "note": note,
        "peg_sightings": run.peg_sightings,
        "sim_time_s": run.sim_time_s,
    }
    deg = np.degrees
    text = (
        f"wrote {out}: {r.views} views, {r.residual_px:.2f} px RMS\n"
        f"  joint offsets (deg): {np.round(deg(r.joint_offsets_rad), 3).tolist()} "
        f"+- {np.round(deg(r.std['joint_offsets_rad']), 3).tolist()}\n"
        f"  camera offset (mm): {np.round(1000 * r.camera_offset_m, 2).tolist()} "
        f"+- {np.round(1000 * r.std['camera_offset_m'], 2).tolist()}\n"
        f"  camera rotation (deg): {np.round(deg(r.camera_rotation_rad), 3).tolist()} "
        f"+- {np.round(deg(r.std['camera_rotation_rad']), 3).tolist()}\n"
        f"  PCA9685 oscillator scale: {r.oscillator_scale:.5f}; "
        f"servo play: {1000 * r.play_rad:.2f} mrad"
    )
    for name, why in r.held.items():
        text += f"\n  held: {name}: {why}"
    text += f"\n{note}"
    if r.poorly_determined:
        text += (
            f"\n  poorly determined (standard deviation beyond the goal): {', '.join(r.poorly_determined)}; "
            "take more views (--views) or another --seed"
        )
    emit(data, args.json, text)
    return EXIT_OK


def _station(args, params, spec, parked, tap=None):
    """The simulated robot parked in front of the ChArUco board (--sim), or the real one;
    with --sim --firmware, the simulated robot driven through the real robot's host code
    (serial link, driver, hardware station) and pegbot-fw under simavr, as `pegbot sim
    --firmware` drives it: the hardware path of `calibrate arm`, on the simulation's clock.
    What it does goes to the RunTap `tap`'s sinks, if given. Returns (station, closer)."""
    from pegbot.stations import open_station

    wrap = None if tap is None else tap.attach
    if args.sim and args.firmware:
        scenario = parked(load_scenario_arg(args.scenario))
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
        scenario = parked(load_scenario_arg(args.scenario))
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


def cmd_calibrate_camera(args) -> int:
    """The RealSense's own colour intrinsics into calibration.toml's [camera]."""
    from pegbot.commands._common import open_realsense

    params = load_params(args)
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
    _pdf(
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
    _gauge(out, args.radius)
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
    _target(out, board)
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


def _target(out: Path, board) -> None:
    """The three dark rings at true size on an A4 page (vector), the board's outline and a
    cross at the hole's centre, to glue on the board and drill through."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Annulus, Rectangle

    w_mm, h_mm = 210.0, 297.0
    fig = plt.figure(figsize=(w_mm / 25.4, h_mm / 25.4))
    ax = fig.add_axes([0, 0, 1, 1])
    ax.set_xlim(-w_mm / 2, w_mm / 2)
    ax.set_ylim(-h_mm / 2, h_mm / 2)
    ax.set_aspect("equal")
    ax.set_axis_off()
    half = 500 * board.ring_width_m
    for r in board.ring_centre_radii_m:
        ax.add_patch(Annulus((0, 0), 1000 * r + half, 2 * half, color="black", lw=0))
    bw, bh = 1000 * board.width_m, 1000 * board.height_m
    ax.add_patch(Rectangle((-bw / 2, -bh / 2), bw, bh, fill=False, lw=0.3, ls="--"))
    cross = 1000 * board.hole_radius_m
    ax.plot([-cross, cross], [0, 0], "k-", lw=0.3)
    ax.plot([0, 0], [-cross, cross], "k-", lw=0.3)
    ax.text(
        0,
        -bh / 2 - 8,
        f"pegbot target: print at 100 %, cut on the dashed line ({bw:g} x {bh:g} mm), drill a "
        f"{2 * cross:g} mm hole at the cross",
        ha="center",
        fontsize=7,
    )
    _save(fig, out)


def _pdf(out: Path, image: np.ndarray, width_m: float, height_m: float, caption: str) -> None:
    """`image` on an A4 page at its true size (m), with a caption under it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(210 / 25.4, 297 / 25.4))
    left, bottom = (0.21 - width_m) / 2 / 0.21, (0.297 - height_m) / 2 / 0.297
    ax = fig.add_axes([left, bottom, width_m / 0.21, height_m / 0.297])
    ax.imshow(image, cmap="gray", vmin=0, vmax=255, interpolation="nearest")
    ax.set_axis_off()
    fig.text(0.5, bottom - 0.02, caption, ha="center", va="top", fontsize=7)
    fig.text(0.5, 0.04, "A4 page (210 x 297 mm); print without scaling", ha="center", fontsize=6)
    _save(fig, out)


def _gauge(out: Path, radius_m: float) -> None:
    """A half-circle protractor (ticks every degree, long every 5, numbered every 15) of
    `radius_m`, centre marked: hold the horn's axis on the centre, read its arm's angle."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(210 / 25.4, 297 / 25.4))
    s = 1000 * radius_m
    size = 1.25 * s
    w_mm, h_mm = 210.0, 297.0
    ax = fig.add_axes(
        [(w_mm / 2 - size) / w_mm, (h_mm / 2 - size / 2) / h_mm, 2 * size / w_mm, 1.25 * size / h_mm]
    )
    ax.set_xlim(-size, size)
    ax.set_ylim(-0.25 * size, size)
    ax.set_aspect("equal")
    ax.set_axis_off()
    for deg in range(0, 181):
        a = np.radians(deg)
        r0 = s * (0.85 if deg % 5 == 0 else 0.92)
        ax.plot(
            [r0 * np.cos(a), s * np.cos(a)], [r0 * np.sin(a), s * np.sin(a)], "k-", lw=0.3 if deg % 5 else 0.6
        )
        if deg % 15 == 0:
            ax.text(
                0.78 * s * np.cos(a), 0.78 * s * np.sin(a), f"{deg}", ha="center", va="center", fontsize=6
            )
        if deg % 45 == 0:
            ax.plot([0, s * np.cos(a)], [0, s * np.sin(a)], "k-", lw=0.25)
    ax.plot([-s, s], [0, 0], "k-", lw=0.5)
    ax.plot(0, 0, "k+", ms=12)
    ax.text(0, -0.12 * s, f"pegbot angle gauge, radius {s:g} mm: print at 100 %", ha="center", fontsize=7)
    _save(fig, out)


def _save(fig, out: Path) -> None:
    import matplotlib.pyplot as plt

    try:
        write_atomic(out, lambda tmp: fig.savefig(tmp))
    finally:
        plt.close(fig)


def register(sub, common) -> None:
    p = sub.add_parser(
        "calibrate", help="measure the robot: the arm and camera, the board and gauge to print"
    )
    cal = p.add_subparsers(dest="what", required=True, metavar="WHAT")

    a = cal.add_parser(
        "arm",
        parents=[common],
        help="kinematic and hand-eye calibration from views of a ChArUco board (writes calibration.toml)",
    )
    a.add_argument("--sim", action="store_true", help="calibrate the simulated robot of --scenario")
    a.add_argument(
        "--scenario", metavar="FILE", help="with --sim: the robot's errors and flaws (TOML, m, rad)"
    )
    a.add_argument(
        "--firmware",
        action="store_true",
        help="with --sim: through the real robot's host code and pegbot-fw under simavr (firmware "
        "in the loop, on the simulation's clock; needs the firmware toolchain and libsimavr)",
    )
    a.add_argument(
        "--serial-log",
        metavar="FILE",
        help="every serial line sent and received (JSON lines; --port or --firmware)",
    )
    a.add_argument("--port", help="the Uno's serial port (real robot)")
    a.add_argument("--timeout", type=reply_timeout, default=0.1, help="serial reply timeout per attempt (s)")
    add_record_arg(a, "the calibration's views")
    add_viz_args(a)
    a.add_argument("--board", metavar="CHARUCO.toml", help="the ChArUco board (default: the packaged one; m)")
    a.add_argument("--views", type=int, default=20, help=f"views to take (count, {MIN_VIEWS} to {MAX_VIEWS})")
    a.add_argument(
        "--travel", type=finite_float, default=0.08, help="the car's travel between its two stops (m)"
    )
    a.add_argument("--seed", type=int, default=0, help="seed of the candidate poses (integer)")
    a.add_argument("--out", metavar="FILE.toml", help=OUT_HELP)
    a.add_argument("--json", action="store_true", help="print JSON {joint_offsets_rad, camera_offset_m, ...}")
    a.set_defaults(func=cmd_calibrate_arm)

    from pegbot.commands.jog import register_calibrate

    register_calibrate(cal, common)

    c = cal.add_parser(
        "camera", parents=[common], help="the RealSense's own intrinsics (px) into calibration.toml"
    )
    c.add_argument("--out", metavar="FILE.toml", help=OUT_HELP)
    c.add_argument("--json", action="store_true", help="print JSON {out, color, depth, ...} (px, m)")
    c.set_defaults(func=cmd_calibrate_camera)

    b = cal.add_parser("board", parents=[common], help="write the ChArUco board to print (PDF, true size)")
    b.add_argument("--board", metavar="CHARUCO.toml", help="the ChArUco board (default: the packaged one; m)")
    b.add_argument("--out", required=True, metavar="FILE.pdf", help="where to write it")
    b.add_argument("--json", action="store_true", help="print JSON {out, width_m, height_m}")
    b.set_defaults(func=cmd_calibrate_board)

    g = cal.add_parser(
        "gauge", parents=[common], help="write a printable angle gauge for the servo horns (PDF)"
    )
    g.add_argument("--out", required=True, metavar="FILE.pdf", help="where to write it")
    g.add_argument("--radius", type=finite_float, default=0.06, help="the gauge's radius (m)")
    g.add_argument("--json", action="store_true", help="print JSON {out, radius_m}")
    g.set_defaults(func=cmd_calibrate_gauge)

    t = cal.add_parser(
        "target", parents=[common], help="write the three-ring target to print at true size (PDF)"
    )
    t.add_argument("--out", required=True, metavar="FILE.pdf", help="where to write it")
    t.add_argument(
        "--board", metavar="BOARD.toml", help="the board and its rings (m; default: the packaged one)"
    )
    t.add_argument("--json", action="store_true", help="print JSON {out, ring_centre_radii_m, ring_width_m}")
    t.set_defaults(func=cmd_calibrate_target)
