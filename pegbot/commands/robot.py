"""`pegbot emulate`, `ping`, `execute` and `run`: the Uno (real or emulated) and the real robot."""

from __future__ import annotations

import sys
import time

from pegbot.commands._common import (
    EXIT_DEVICE,
    EXIT_MISSION_FAILED,
    EXIT_OK,
    EXIT_UNREACHABLE,
    add_record_arg,
    add_viz_args,
    bounded_float,
    calibration_line,
    check_output_file,
    close_tap,
    device_errors,
    emit,
    finite_float,
    load_params,
    open_board,
    open_realsense,
    reply_timeout,
    run_tap,
)
from pegbot.exceptions import UsageError


def cmd_emulate(args) -> int:
    from pegbot.robot_io.firmware_loop.emulator import Emulator, make_vars

    params = load_params(args)  # the firmware is built with its PCA9685 figures
    if args.make_vars:
        print(" ".join(f"{k}={v}" for k, v in make_vars(params).items()))
        return EXIT_OK
    with Emulator(realtime=not args.free_running, log_path=args.log, params=params) as emu:
        # SIGTERM and SIGHUP end it as Ctrl-C does (pegbot.interrupts): the harness goes too
        print(f"PTY {emu.pty}", flush=True)
        print(
            f"pegbot emulate: pegbot-fw under simavr; event log {emu.log_path}; Ctrl-C to stop",
            file=sys.stderr,
        )
        try:
            while emu.alive():
                time.sleep(0.5)
        except KeyboardInterrupt:
            pass
    return EXIT_OK


def cmd_ping(args) -> int:
    params = load_params(args)
    handle = open_board(args, params, start=None)
    try:
        hello = handle.board.connect()
        status = handle.board.status()
    finally:
        handle.close()
    data = {"firmware": hello["firmware"], "protocol": hello["protocol"], "status": status}
    text = (
        f"{hello['firmware']} protocol {hello['protocol']} on {args.port}\n"
        f"  watchdog {'tripped (the tracks were stopped)' if status['watchdog_tripped'] else 'not tripped'}; "
        f"lines: {status['good_lines']} good, {status['bad_lines']} bad; last error {status['last_error']}"
    )
    emit(data, args.json, text)
    return EXIT_OK


def cmd_execute(args) -> int:
    from pegbot.models.servo_codec import ServoCodec
    from pegbot.planning.plan_io import PlanFileError, load_plan
    from pegbot.robot_io.hardware.plan_player import check_plan, play
    from pegbot.robot_io.hardware.protocol import encode

    params = load_params(args)
    try:
        samples = load_plan(args.plan)
    except PlanFileError as e:
        raise UsageError(str(e)) from None
    problems = check_plan(samples, params)
    if problems:
        print(f"pegbot execute: refusing {args.plan}: " + "; ".join(problems), file=sys.stderr)
        return EXIT_UNREACHABLE
    rate = params.pca9685.frame_hz
    if args.dry_run:
        codec = ServoCodec.from_params(params)
        for k, (ti, counts) in enumerate(zip(samples.frame_t, samples.frame_counts, strict=True)):
            line = encode(k % 65536 + 1, "S", *codec.to_channels(counts)).decode().strip()
            print(f"{ti:8.3f} s  {line}")
        n = len(samples.frame_t)
        print(f"{n} frames at {rate:g} Hz over {samples.t[-1]:.3f} s (dry run: nothing sent)")
        return EXIT_OK
    if args.port is None:
        raise UsageError("--port is needed to play a plan (or --dry-run to print its lines)")
    handle = open_board(args, params, start=None)
    try:
        handle.board.handshake()
        n = play(samples, handle.board.set_servo_counts)
        handle.board.stop()
    finally:
        handle.close()
    print(f"played {n} servo frames at {rate:g} Hz over {samples.t[-1]:.3f} s on {args.port}")
    return EXIT_OK


def cmd_run(args) -> int:
    from pegbot.interrupts import exit_status, interrupted_line
    from pegbot.mission import MissionConfig, SearchConfig
    from pegbot.perception.exceptions import PerceptionError
    from pegbot.perception.sources import REALSENSE_RECORDINGS, FolderSource
    from pegbot.runlog import RunLog
    from pegbot.runs.robot_run import run_mission, stop_after_fault

    params = load_params(args)
    camera = None
    if args.camera.lower().endswith(".mcap"):
        from pegbot.recording.reader import RecordingCameraSource

        camera = RecordingCameraSource(args.camera)
    playback = args.camera if args.camera.lower().endswith(REALSENSE_RECORDINGS) else None
    if args.record_camera is not None:
        if args.camera != "realsense":
            raise UsageError("--record-camera records the RealSense's streams: it needs --camera realsense")
        check_output_file(args.record_camera, "camera recording", REALSENSE_RECORDINGS)
    tap = run_tap(args, params)  # the outputs checked before anything starts
    print(f"pegbot run: {calibration_line(params)}", file=sys.stderr, flush=True)
    log = RunLog(args.log, deferred=True)  # written once the board answers
    log.write("model", robot=params.file, calibration=params.calibration_file)
    if camera is None and (args.camera == "realsense" or playback is not None):
        camera = open_realsense(params, log, "run", record_to=args.record_camera, playback=playback)
    elif camera is None:
        try:
            camera = FolderSource(args.camera)
        except PerceptionError as e:
            raise UsageError(str(e)) from None
    live = None
    if args.live:
        from pegbot.preview import LiveArmView, shared_meshcat

        meshcat = shared_meshcat()
        meshcat.Delete()
        live = LiveArmView(params, meshcat)
        print(f"pegbot run: live view at {meshcat.web_url()}", file=sys.stderr, flush=True)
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


def cmd_park(args) -> int:
    from pegbot.robot_io.hardware.station import park_pose

    params = load_params(args)
    with open_board(args, params, start="park") as station:
        station.wait(args.hold)
        station.halt()
    q = park_pose(params)
    emit(
        {"park_q": q.tolist()},
        args.json,
        f"arm held at its park pose {[round(float(x), 4) for x in q]} rad on {args.port}",
    )
    return EXIT_OK


def cmd_drive(args) -> int:
    from pegbot.drive import run_step, track_steps

    params = load_params(args)
    m = params.motors
    duty = args.duty if args.duty is not None else min(m.pwm_max, m.pwm_dead_zone + 20)
    if not m.pwm_dead_zone < duty <= m.pwm_max:
        raise UsageError(
            f"--duty {duty} must lie above the motors' dead zone ({m.pwm_dead_zone}) and at most "
            f"{m.pwm_max} (PWM)"
        )
    if not 0.1 <= args.seconds <= 3.0:
        raise UsageError(f"--seconds must be 0.1-3 s, got {args.seconds:g}")
    if not 0.0 <= args.pause <= 5.0:
        raise UsageError(f"--pause must be 0-5 s, got {args.pause:g}")
    steps = track_steps(duty)
    handle = open_board(args, params, start=None)
    board, done = handle.board, []
    try:
        board.handshake()
        for step in steps:
            if not args.json:
                print(f"now {step.what} (PWM {step.left} / {step.right}) for {args.seconds:g} s", flush=True)
            run_step(board, step, args.seconds)
            done.append({"what": step.what, "left_pwm": step.left, "right_pwm": step.right})
            board.link.clock.sleep(args.pause)
    except device_errors() as e:
        print(f"pegbot drive: error: {e} (motors stopped by the board's watchdog)", file=sys.stderr)
        return EXIT_DEVICE
    finally:
        handle.close()
    emit(
        {"steps": done, "seconds": args.seconds},
        args.json,
        "if a track turned the wrong way, swap that motor's two wires at the L298N; if the sides "
        "were swapped, swap the two motors' outputs (docs/hardware.md)",
    )
    return EXIT_OK


def avrdude_reason(output: str) -> str:
    """Why avrdude failed, from its output: the first line that says so (an error, a port it
    cannot open, a programmer that does not answer), not its sign-off "avrdude done"."""
    import re

    lines = [x.strip() for x in output.splitlines() if x.strip()]
    lines = [x for x in lines if not re.search(r"avrdude(\.exe)?(:)? done|thank you", x, re.I)]
    said = [x for x in lines if re.search(r"error|can't|cannot|not |fail|timeout|refused|denied", x, re.I)]
    return (said or lines or ["no output"])[0]


def avrdude_command(port: str, hex_path) -> list[str]:
    """avrdude's argument list that uploads `hex_path` to an Uno on `port` through its
    bootloader (115,200 baud): no shell, so no path is split at a space."""
    return ["avrdude", "-p", "atmega328p", "-c", "arduino", "-P", str(port), "-b", "115200", "-D",
            "-U", f"flash:w:{hex_path}:i"]  # fmt: skip


def cmd_flash(args) -> int:
    import shutil
    import subprocess

    from pegbot.robot_io.exceptions import EmulatorError
    from pegbot.robot_io.firmware_loop.emulator import build, make_vars

    params = load_params(args)
    if ":" in args.port:
        raise UsageError(f"--port {args.port!r}: avrdude cannot take a ':' in a port name")
    if not args.dry_run and shutil.which("avrdude") is None:
        raise UsageError("avrdude is not installed: sudo apt-get install avrdude (docs/hardware.md)")
    variables = make_vars(params)
    try:
        fw = build(variables, harness=False)
    except EmulatorError as e:
        raise UsageError(str(e)) from None
    if ":" in str(fw.hex):
        raise UsageError(
            f"the firmware's path {fw.hex} holds a ':' (avrdude splits there); set PEGBOT_CACHE_DIR"
        )
    cmd = avrdude_command(args.port, fw.hex)
    data = {"hex": str(fw.hex), "make_vars": variables, "command": cmd}
    if args.dry_run:
        emit(data, args.json, " ".join(cmd))
        return EXIT_OK
    r = subprocess.run(cmd, capture_output=True, text=True)
    if r.returncode != 0:
        reason = avrdude_reason(f"{r.stderr}\n{r.stdout}")
        print(f"pegbot flash: error: avrdude failed on {args.port}: {reason}", file=sys.stderr)
        return EXIT_DEVICE
    emit(
        data,
        args.json,
        f"flashed pegbot-fw ({fw.hex}) to {args.port}; check it with pegbot ping --port {args.port}",
    )
    return EXIT_OK


def register(sub, common) -> None:
    p = sub.add_parser(
        "flash",
        parents=[common],
        help="build pegbot-fw for robot.toml's servos and PCA9685 and upload it to the Uno with avrdude",
    )
    p.add_argument("--port", required=True, help="the Uno's serial port (/dev/ttyACM0, say)")
    p.add_argument("--dry-run", action="store_true", help="build, print the avrdude command, upload nothing")
    p.add_argument("--json", action="store_true", help="print JSON {hex, make_vars, command}")
    p.set_defaults(func=cmd_flash)

    p = sub.add_parser(
        "drive",
        parents=[common],
        help="check the tracks: the left, the right, both ahead, both back, each at a low duty for a moment",
    )
    p.add_argument("--port", required=True, help="the Uno's serial port")
    p.add_argument("--timeout", type=reply_timeout, default=0.1, help="serial reply timeout per attempt (s)")
    p.add_argument(
        "--duty", type=int, help="the PWM duty (default: 20 above robot.toml's motors.pwm_dead_zone)"
    )
    p.add_argument("--seconds", type=finite_float, default=0.5, help="how long each step turns (s)")
    p.add_argument("--pause", type=finite_float, default=0.5, help="the stop between steps (s)")
    p.add_argument("--json", action="store_true", help="print JSON {steps: [{what, left_pwm, right_pwm}]}")
    p.set_defaults(func=cmd_drive)

    p = sub.add_parser(
        "park",
        parents=[common],
        help="hold the arm at its park pose (robot.toml arm.park_q, rad) before power-off",
    )
    p.add_argument("--port", required=True, help="the Uno's serial port")
    p.add_argument("--timeout", type=reply_timeout, default=0.1, help="serial reply timeout per attempt (s)")
    p.add_argument(
        "--hold", type=bounded_float(0.0, 3600.0, "s"), default=1.0, help="how long to hold it (s, 0-3600)"
    )
    p.add_argument("--json", action="store_true", help="print JSON {park_q (rad)}")
    p.set_defaults(func=cmd_park)

    p = sub.add_parser(
        "emulate", parents=[common], help="run pegbot-fw under simavr; print 'PTY <path>' first"
    )
    p.add_argument("--log", metavar="EVENTS.log", help="event log of PCA9685 writes and motor pins (t in us)")
    p.add_argument("--free-running", action="store_true", help="do not pace the emulated clock to real time")
    p.add_argument(
        "--make-vars",
        action="store_true",
        help="only print the firmware Makefile's variables for --params (baud, PCA9685 prescale and "
        "counts), for `make -C robot_io/hardware/firmware flash`",
    )
    p.set_defaults(func=cmd_emulate)

    for name, func, text in (
        ("ping", cmd_ping, "handshake with the board: firmware, protocol version, status"),
        ("execute", cmd_execute, "play a plan (pegbot plan --out) on the servos at 50 Hz"),
        ("run", cmd_run, "the mission on the real robot (m, rad, s)"),
    ):
        p = sub.add_parser(name, parents=[common], help=text)
        if name == "execute":
            p.add_argument(
                "plan", metavar="PLAN.json", help="a plan written by `pegbot plan --out` (SI units)"
            )
            p.add_argument(
                "--dry-run", action="store_true", help="print the lines it would send; send nothing"
            )
        p.add_argument(
            "--port", required=name != "execute", help="serial port of the Uno, or the emulator's pty"
        )
        p.add_argument("--timeout", type=reply_timeout, default=0.1, help="reply timeout per attempt (s)")
        p.add_argument(
            "--serial-log",
            metavar="LINES.jsonl",
            help='every line sent and received, as it goes: {"t": s since the epoch, '
            '"dir": "tx"|"rx", "line"}',
        )
        if name == "ping":
            p.add_argument("--json", action="store_true", help="print JSON {firmware, protocol, status}")
        if name == "run":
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
        p.set_defaults(func=func)
