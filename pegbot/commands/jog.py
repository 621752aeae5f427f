"""`pegbot jog` and `pegbot calibrate servo`: one joint at a time on the robot, the emulated
Uno or the simulator (rad; degrees with --degrees; pulses in us)."""

from __future__ import annotations

import math
import sys

from pegbot.commands._common import (
    EXIT_DEVICE,
    EXIT_OK,
    OUT_HELP,
    calibration_out,
    device_errors,
    emit,
    finite_float,
    load_params,
    open_board,
    write_calibration_for,
)
from pegbot.exceptions import UsageError
from pegbot.robot_io.hardware.station import park_pose


def open_jog_station(args, params):
    """(station, start pose (rad), close): the simulated robot (--sim) at home, or the board
    on --port, whose first frame after the reset that opening the port causes (its outputs
    off until then) is the park pose, where the arm was left."""
    from pegbot.stations import open_station

    if args.sim:
        from pegbot.commands._common import load_scenario_arg

        handle = open_station("sim", params, scenario=load_scenario_arg(args.scenario), start=None)
        return handle.station, handle.station.servo_echo(), handle.close
    handle = open_board(args, params, start="park")

    def close():
        handle.station.stop()
        handle.close()

    return handle.station, park_pose(params), close


def cmd_jog(args) -> int:
    from pegbot.jog import Jogger, interactive

    params = load_params(args)
    if (args.to is None) != (args.joint is None) and args.channel is None:
        raise UsageError("--joint and --to go together (or --channel and --us, or neither: the keyboard)")
    if (args.channel is None) != (args.us is None):
        raise UsageError("--channel and --us go together")
    if args.joint is not None and args.joint not in params.joint_names:
        raise UsageError(f"--joint {args.joint!r}: the joints are {list(params.joint_names)}")
    channels = sorted(c.channel for c in params.calibrations)
    if args.channel is not None and args.channel not in channels:
        raise UsageError(f"--channel {args.channel}: the servos are on channels {channels}")
    try:
        station, q0, close = open_jog_station(args, params)
    except device_errors() as e:
        print(f"pegbot jog: error: {e}", file=sys.stderr)
        return EXIT_DEVICE
    try:
        jogger = Jogger(station, params, q0)
        if args.joint is not None:
            value = math.radians(args.to) if args.degrees else args.to
            j = jogger.joint_index(args.joint)
            jogger.set_joint(j, value)
            jogger.joint = j
        elif args.channel is not None:
            jogger.set_pulse(args.channel, args.us)
            jogger.joint = [c.channel for c in params.calibrations].index(args.channel)
        else:
            interactive(jogger, sys.stdin, sys.stdout)
            return EXIT_OK
        station.wait(0.2)
    except device_errors() as e:
        print(f"pegbot jog: error: {e}", file=sys.stderr)
        return EXIT_DEVICE
    finally:
        close()
    s = jogger.state()
    s["q_all_rad"] = jogger.q.tolist()
    unit = f"{math.degrees(s['q_rad']):.2f} deg" if args.degrees else f"{s['q_rad']:.4f} rad"
    emit(s, args.json, f"{s['joint']} at {unit} (pulse {s['pulse_us']:.1f} us, count {s['count']})")
    return EXIT_OK


def cmd_calibrate_servo(args) -> int:

    from pegbot.jog import Jogger, interactive
    from pegbot.models.calibration import servo_overlay

    params = load_params(args)
    out = calibration_out(args)
    if args.name not in params.joint_names:
        raise UsageError(f"no joint {args.name!r}; the joints are {list(params.joint_names)}")
    a, b = args.horn_angles
    if not (0.0 <= a <= math.pi and 0.0 <= b <= math.pi) or abs(a - b) < 0.5:
        raise UsageError(f"--horn-angles must lie in [0, pi] rad and at least 0.5 rad apart, got {a} {b}")
    try:
        station, q0, close = open_jog_station(args, params)
    except device_errors() as e:
        print(f"pegbot calibrate servo: error: {e}", file=sys.stderr)
        return EXIT_DEVICE
    jogger = Jogger(station, params, q0)
    j = jogger.joint_index(args.name)
    jogger.joint = j
    tick_us = params.pca9685.tick_s * 1e6
    pulses: list[float] = []
    angles = (a, b)

    def record(jg) -> bool:
        pulses.append(float(jg.codec.encode(jg.q)[j] * tick_us))  # what the board is sent
        print(f"recorded {pulses[-1]:.1f} us at horn angle {angles[len(pulses) - 1]:.4f} rad", flush=True)
        if len(pulses) < 2:
            print(f"now bring the horn to {math.degrees(b):.1f} deg on the gauge, Enter", flush=True)
        return len(pulses) < 2

    try:
        jg_prompt = f"bring {args.name}'s horn to {math.degrees(a):.1f} deg on the gauge (+/- move it), Enter"
        interactive(jogger, sys.stdin, sys.stdout, on_enter=record, prompt=jg_prompt)
    except device_errors() as e:
        print(f"pegbot calibrate servo: error: {e}", file=sys.stderr)
        return EXIT_DEVICE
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


def _robot_args(p) -> None:
    p.add_argument("--sim", action="store_true", help="the simulated robot instead of the board")
    p.add_argument("--scenario", metavar="FILE", help="with --sim: the simulated world (TOML, m, rad)")
    p.add_argument("--port", help="the Uno's serial port")
    p.add_argument("--timeout", type=finite_float, default=0.1, help="serial reply timeout per attempt (s)")
    p.add_argument("--json", action="store_true", help="print JSON")


def register(sub, common) -> None:
    p = sub.add_parser(
        "jog",
        parents=[common],
        help="move one joint (rad, deg with --degrees) or channel (us), clamped, at the speed limit",
    )
    _robot_args(p)
    p.add_argument("--joint", help="the joint to move (yaw, shoulder, elbow, wrist)")
    p.add_argument("--to", type=finite_float, help="its angle (rad; deg with --degrees)")
    p.add_argument("--degrees", action="store_true", help="--to and the output in degrees")
    p.add_argument("--channel", type=int, help="a PCA9685 channel instead of a joint")
    p.add_argument(
        "--us", type=finite_float, help="with --channel: the pulse (us), clamped to its joint's limits"
    )
    p.set_defaults(func=cmd_jog)


def register_calibrate(cal, common) -> None:
    """`pegbot calibrate servo NAME` (added to `pegbot calibrate`)."""
    p = cal.add_parser(
        "servo",
        parents=[common],
        help="two-point pulse calibration of one servo against the printed gauge (writes calibration.toml)",
    )
    p.add_argument("name", help="the joint (yaw, shoulder, elbow, wrist)")
    _robot_args(p)
    p.add_argument(
        "--horn-angles",
        nargs=2,
        type=finite_float,
        default=(math.pi / 4, 3 * math.pi / 4),
        metavar="RAD",
        help="the two gauge angles the horn is brought to (rad; default 45 and 135 deg)",
    )
    p.add_argument("--out", metavar="FILE.toml", help=OUT_HELP)
    p.set_defaults(func=cmd_calibrate_servo)
