"""`pegbot drive`: each track turned a moment, to check the wiring (PWM duties, s)."""

from __future__ import annotations

import sys

from pegbot.commands._common import (
    EXIT_DEVICE,
    EXIT_OK,
    device_errors,
    emit,
    finite_float,
    load_params,
    open_board,
    require_port,
)
from pegbot.commands.options import add_command, board_options, json_option
from pegbot.exceptions import UsageError


def cmd_drive(args) -> int:
    from pegbot.drive import run_step, track_steps

    require_port(args)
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


def register(sub) -> None:
    p = add_command(
        sub,
        "drive",
        cmd_drive,
        "check the tracks: the left, the right, both ahead, both back, each at a low duty for a moment",
        board_options(),
        json_option(),
    )
    p.add_argument(
        "--duty", type=int, help="the PWM duty (default: 20 above robot.toml's motors.pwm_dead_zone)"
    )
    p.add_argument("--seconds", type=finite_float, default=0.5, help="how long each step turns (s)")
    p.add_argument("--pause", type=finite_float, default=0.5, help="the stop between steps (s)")
