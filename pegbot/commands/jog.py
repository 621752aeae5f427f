"""`pegbot jog` and `pegbot calibrate servo`: one joint at a time on the robot, the emulated
Uno or the simulator (rad; degrees with --degrees; pulses in us)."""

from __future__ import annotations

import math
import sys

from pegbot.commands._common import (
    EXIT_OK,
    emit,
    finite_float,
    load_params,
    open_board,
)
from pegbot.commands.options import add_command, board_options, json_option, sim_options
from pegbot.exceptions import UsageError
from pegbot.models.params import ServoCalibration


def open_jog_station(args, params):
    """(station, start pose (rad), close): the simulated robot (--sim) at home, or the board
    on --port, whose first frame after the reset that opening the port causes (its outputs
    off until then) is where pegbot last left the arm on that port (the park pose without a
    record: `pegbot.arm_state`), so that one jog after another does not snap it to park."""
    from pegbot.stations import open_station

    if args.sim and args.port is not None:
        raise UsageError("--sim or --port: the simulated robot or the board, not both")
    if args.sim:
        from pegbot.commands._common import load_scenario_arg

        handle = open_station(params, "sim", scenario=load_scenario_arg(args.scenario, params), start=None)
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
        if not isinstance(cal, ServoCalibration):
            raise UsageError(
                f"--us is a hobby servo's pulse width; the {cal.joint} servo (ID {cal.channel}) takes "
                "encoder steps on its bus: give --joint with --to"
            )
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
    pulse = "" if s["pulse_us"] is None else f"pulse {s['pulse_us']:.1f} us, "
    emit(s, args.json, f"{s['joint']} at {unit} ({pulse}count {s['count']})")
    return EXIT_OK


def register(sub) -> None:
    p = add_command(
        sub,
        "jog",
        cmd_jog,
        "move one joint (rad, deg with --degrees) or channel (us) at the speed limit; a target outside "
        "its range is refused",
        sim_options(),
        board_options(),
        json_option(),
    )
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
