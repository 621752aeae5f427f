"""`pegbot execute`: a plan (`pegbot plan --out`) played on the servos at its frame rate."""

from __future__ import annotations

import sys

from pegbot.commands._common import (
    EXIT_OK,
    EXIT_UNREACHABLE,
    load_params,
    open_board,
)
from pegbot.commands.options import add_command, board_options
from pegbot.exceptions import UsageError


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


def register(sub) -> None:
    p = add_command(
        sub, "execute", cmd_execute, "play a plan (pegbot plan --out) on the servos at 50 Hz", board_options()
    )
    p.add_argument("plan", metavar="PLAN.json", help="a plan written by `pegbot plan --out` (SI units)")
    p.add_argument("--dry-run", action="store_true", help="print the lines it would send; send nothing")
