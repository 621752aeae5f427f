"""`pegbot emulate`: pegbot-fw under simavr on a pseudo-terminal, for the host code to talk to."""

from __future__ import annotations

import sys
import time

from pegbot.commands._common import (
    EXIT_OK,
    load_params,
)
from pegbot.commands.options import add_command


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


def register(sub) -> None:
    p = add_command(sub, "emulate", cmd_emulate, "run pegbot-fw under simavr; print 'PTY <path>' first")
    p.add_argument("--log", metavar="EVENTS.log", help="event log of PCA9685 writes and motor pins (t in us)")
    p.add_argument("--free-running", action="store_true", help="do not pace the emulated clock to real time")
    p.add_argument(
        "--make-vars",
        action="store_true",
        help="only print the firmware Makefile's variables for --params (baud, PCA9685 prescale and "
        "counts), for `make -C robot_io/hardware/firmware flash`",
    )
