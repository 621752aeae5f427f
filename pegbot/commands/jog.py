"""`pegbot jog` and `pegbot calibrate servo`: one joint at a time on the robot, the emulated
Uno or the simulator (rad; degrees with --degrees; pulses in us)."""

from __future__ import annotations

import math
import sys

from pegbot.commands._common import (
    EXIT_OK,
    OUT_HELP,
    calibration_out,
    emit,
    finite_float,
    load_params,
    open_board,
    reply_timeout,
    write_calibration_for,
)
from pegbot.exceptions import UsageError


def open_jog_station(args, params):
    """(station, start pose (rad), close): the simulated robot (--sim) at home, or the board
    on --port, whose first frame after the reset that opening the port causes (its outputs
    off until then) is where pegbot last left the arm on that port (the park pose without a
    record: `pegbot.arm_state`), so that one jog after another does not snap it to park."""
    from pegbot.stations import open_station

    if args.sim:
        from pegbot.commands._common import load_scenario_arg

        handle = open_station(params, "sim", scenario=load_scenario_arg(args.scenario), start=None)
        return handle.station, handle.station.servo_echo(), handle.close
    handle = open_board(args, params, start="last")

    def close():
        try:
            handle.station.halt()
        finally:
            handle.close()  # the arm's pose recorded: the next command on this port starts there

    return handle.station, handle.station.servo_echo(), close


def _target(args, params) -> float | None:
    """The one-shot target of --to or --us as a joint angle (rad), checked against the
    joint's limits and its servo's reach: refused, never clamped."""
    if args.joint is not None:
        j = params.joint_names.index(args.joint)
        value = math.radians(args.to) if args.degrees else args.to
        given = f"--to {args.to:g}{' deg' if args.degrees else ' rad'}"
    elif args.channel is not None:
        j = [c.channel for c in params.calibrations].index(args.channel)
        cal = params.calibrations[j]
        if not cal.pulse_min_us <= args.us <= cal.pulse_max_us:
            raise UsageError(
                f"--us {args.us:g} us lies outside the {cal.joint} servo's {cal.pulse_min_us:g}-"
                f"{cal.pulse_max_us:g} us (--us is in microseconds)"
            )
        value = float(cal.pulse_us_to_joint(args.us))
        given = f"--us {args.us:g} us ({value:.4f} rad)"
    else:
        return None
    lo, hi = float(params.limits.lower[j]), float(params.limits.upper[j])
    r_lo, r_hi = params.calibrations[j].reach_rad()
    lo, hi = max(lo, r_lo), min(hi, r_hi)
    if not lo - 1e-9 <= value <= hi + 1e-9:
        hint = "" if args.degrees or args.channel is not None else "; --to is in rad (--degrees for degrees)"
        raise UsageError(
            f"{given} lies outside the {params.joint_names[j]}'s range {lo:.4f} to {hi:.4f} rad "
            f"({math.degrees(lo):.1f} to {math.degrees(hi):.1f} deg: its limits and its servo's reach){hint}"
        )
    return value


def cmd_jog(args) -> int:
    from pegbot.jog import Jogger, interactive

    params = load_params(args)
    if not args.sim and args.port is None:
        raise UsageError("--port is needed for the robot (or --sim for the simulated one)")
    if (args.to is None) != (args.joint is None):
        raise UsageError("--joint and --to go together (or --channel and --us, or neither: the keyboard)")
    if (args.channel is None) != (args.us is None):
        raise UsageError("--channel and --us go together")
    if args.joint is not None and args.joint not in params.joint_names:
        raise UsageError(f"--joint {args.joint!r}: the joints are {list(params.joint_names)}")
    channels = sorted(c.channel for c in params.calibrations)
    if args.channel is not None and args.channel not in channels:
        raise UsageError(f"--channel {args.channel}: the servos are on channels {channels}")
    target = _target(args, params)
    station, q0, close = open_jog_station(args, params)
    try:
        jogger = Jogger(station, params, q0)
        if target is not None:
            name = args.joint or params.calibrations[channels.index(args.channel)].joint
            j = jogger.joint_index(name)
            jogger.set_joint(j, target)
            jogger.joint = j
        else:
            interactive(jogger, sys.stdin, sys.stdout)
            return EXIT_OK
        station.wait(0.2)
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


def _robot_args(p) -> None:
    where = p.add_mutually_exclusive_group()
    where.add_argument("--sim", action="store_true", help="the simulated robot instead of the board")
    where.add_argument("--port", help="the Uno's serial port")
    p.add_argument("--scenario", metavar="FILE", help="with --sim: the simulated world (TOML, m, rad)")
    p.add_argument("--timeout", type=reply_timeout, default=0.1, help="serial reply timeout per attempt (s)")
    p.add_argument("--json", action="store_true", help="print JSON")


def register(sub, common) -> None:
    p = sub.add_parser(
        "jog",
        parents=[common],
        help="move one joint (rad, deg with --degrees) or channel (us) at the speed limit; a target outside "
        "its range is refused",
    )
    _robot_args(p)
    which = p.add_mutually_exclusive_group()
    which.add_argument("--joint", help="the joint to move (yaw, shoulder, elbow, wrist)")
    which.add_argument("--channel", type=int, help="a PCA9685 channel instead of a joint")
    p.add_argument(
        "--to", type=finite_float, metavar="ANGLE", help="with --joint: its angle (rad; deg with --degrees)"
    )
    p.add_argument(
        "--degrees", action="store_true", help="--to and the printed angle in degrees (JSON stays in rad)"
    )
    p.add_argument(
        "--us",
        type=finite_float,
        metavar="PULSE",
        help="with --channel: the pulse (us), inside its servo's range and its joint's limits",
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
        metavar=("A", "B"),
        help="the two gauge angles the horn is brought to (rad; default 45 and 135 deg)",
    )
    p.add_argument("--out", metavar="FILE.toml", help=OUT_HELP)
    p.set_defaults(func=cmd_calibrate_servo)
