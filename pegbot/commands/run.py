"""`pegbot run`: the mission on the real robot (m, rad, s)."""

from __future__ import annotations

import sys

from pegbot.commands._common import (
    EXIT_DEVICE,
    EXIT_MISSION_FAILED,
    EXIT_OK,
    add_record_arg,
    add_viz_args,
    bounded_float,
    calibration_line,
    check_output_file,
    close_tap,
    device_errors,
    load_params,
    open_board,
    open_realsense,
    require_port,
    run_tap,
)
from pegbot.commands.options import add_command, board_options
from pegbot.exceptions import UsageError


def cmd_run(args) -> int:
    from pegbot.interrupts import exit_status, interrupted_line
    from pegbot.mission import MissionConfig, SearchConfig
    from pegbot.runlog import RunLog
    from pegbot.runs.robot_run import run_mission, stop_after_fault

    require_port(args)
    params = load_params(args)
    camera = _recorded_camera(args)
    tap = run_tap(args, params)  # the outputs checked before anything starts
    print(f"pegbot run: {calibration_line(params)}", file=sys.stderr, flush=True)
    log = RunLog(args.log, deferred=True)  # written once the board answers
    log.write("model", robot=params.file, calibration=params.calibration_file)
    camera = camera or _device_camera(args, params, log)
    live = _live_view(params) if args.live else None
    station = handle = None
    try:
        handle = open_board(args, params, camera=camera, start=None)
        if tap is not None:
            tap.listen(log=log, link=handle.board.link)
        station = handle.start("home", live, wrap=None if tap is None else tap.attach)
        log.begin()
        config = MissionConfig(search=SearchConfig(timeout_s=args.search_timeout))
        result = run_mission(station, params, log, config, observer=tap)
    except KeyboardInterrupt as e:
        if station is not None:
            station.halt()
        log.write("interrupted")
        print(f"{interrupted_line('run', e)}; motors stopped, servos holding", file=sys.stderr)
        return exit_status(e)
    except device_errors() as e:
        stopped = stop_after_fault(station, log, e)
        how = "car stopped" if stopped else "the board's watchdog stops the car"
        print(f"pegbot run: error: {e} ({how})", file=sys.stderr)
        return EXIT_DEVICE
    finally:
        if handle is not None:
            handle.close()  # the arm's last pose recorded (the next jog starts there), the link closed
        log.close()
        if tap is not None:
            close_tap(tap, "run")
    verdict = "done" if result.success else f"failed: {result.reason}"
    print(f"mission {verdict}; phases: " + ", ".join(p["name"] for p in result.phases))
    return EXIT_OK if result.success else EXIT_MISSION_FAILED


def _recorded_camera(args):
    """The frames of a recording (--camera RUN.mcap), or None; --record-camera checked."""
    from pegbot.perception.sources import REALSENSE_RECORDINGS

    if args.record_camera is not None:
        if args.camera != "realsense":
            raise UsageError("--record-camera records the RealSense's streams: it needs --camera realsense")
        check_output_file(args.record_camera, "camera recording", REALSENSE_RECORDINGS)
    if not args.camera.lower().endswith(".mcap"):
        return None
    from pegbot.recording.reader import RecordingCameraSource

    return RecordingCameraSource(args.camera)


def _device_camera(args, params, log):
    """The RealSense (or its recording played back), else a folder of images."""
    from pegbot.perception.exceptions import PerceptionError
    from pegbot.perception.sources import REALSENSE_RECORDINGS, FolderSource

    playback = args.camera if args.camera.lower().endswith(REALSENSE_RECORDINGS) else None
    if args.camera == "realsense" or playback is not None:
        return open_realsense(params, log, "run", record_to=args.record_camera, playback=playback)
    try:
        return FolderSource(args.camera)
    except PerceptionError as e:
        raise UsageError(str(e)) from None


def _live_view(params):
    """The arm drawn in Meshcat as it runs (its URL said on stderr)."""
    from pegbot.preview import LiveArmView, shared_meshcat

    meshcat = shared_meshcat()
    meshcat.Delete()
    print(f"pegbot run: live view at {meshcat.web_url()}", file=sys.stderr, flush=True)
    return LiveArmView(params, meshcat)


def register(sub) -> None:
    p = add_command(sub, "run", cmd_run, "the mission on the real robot (m, rad, s)", board_options())
    p.add_argument(
        "--camera",
        default="realsense",
        metavar="realsense|DIR|RUN.mcap|FILE.db3",
        help="the RealSense, a folder of colour/depth images, a recording's frames (--record), or "
        "a RealSense recording (.db3, or .bag from SDKs before 2.56) played back, not in real time",
    )
    p.add_argument(
        "--record-camera",
        metavar="FILE.db3",
        help="also record the RealSense's raw streams there (librealsense's recorder: .db3, or .bag "
        "with SDKs before 2.56)",
    )
    p.add_argument(
        "--log",
        metavar="RUN.jsonl",
        help='the mission\'s events, as they happen: {"event", "wall_time": s since the epoch, '
        '"t": s since the run began, ...} (SI units)',
    )
    p.add_argument(
        "--search-timeout",
        type=bounded_float(0.0, 3600.0, "s", open_low=True),
        default=25.0,
        help="give up the search after this long (s)",
    )
    add_record_arg(p)
    add_viz_args(p)
    p.add_argument(
        "--live",
        action="store_true",
        help="show the arm in Meshcat as it runs (prints its URL): the angles the servos were "
        "told, solid, and those the mission commanded, see-through (rad)",
    )
