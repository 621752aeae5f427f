"""The `pegbot` command line. Units: m, rad, s (degrees only with --degrees)."""

from __future__ import annotations

import argparse
import os
import sys
from collections.abc import Sequence

from pegbot.blas_threads import limit_blas_threads
from pegbot.commands._common import check_log_outputs, check_renderer_env, resolve_robot
from pegbot.commands.options import Parser
from pegbot.models.exceptions import PegbotError

EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for a command killed by it


def version_line() -> str:
    """pegbot's version and the Python and Drake it runs on (without importing Drake)."""
    from importlib.metadata import PackageNotFoundError, version

    from pegbot import __version__

    try:
        drake = version("drake")
    except PackageNotFoundError:
        drake = "not installed"
    return f"pegbot {__version__} (Python {sys.version.split()[0]}, Drake {drake})"


# the subcommands, in the order `pegbot --help` lists them: each a module of pegbot.commands
COMMANDS = (
    "robots", "fk", "ik", "model", "plan", "design", "detect", "render", "sim", "flash", "drive", "park",
    "emulate", "ping", "execute", "run", "jog", "calibrate", "eval", "log", "replay", "demo",
)  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    import importlib

    parser = Parser(
        prog="pegbot",
        description="Model-based peg-in-hole for low-cost mobile manipulators. Units: m, rad, s.",
    )
    parser.add_argument("--version", action="version", version=version_line())
    sub = parser.add_subparsers(dest="command", required=True, parser_class=Parser, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"pegbot.commands.{name}").register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    from pegbot import interrupts

    interrupts.install()
    try:
        args = build_parser().parse_args(argv)
    except KeyboardInterrupt as e:
        return interrupts.exit_status(e)
    from pegbot.logs import configure

    configure(-1 if getattr(args, "quiet", False) else getattr(args, "verbose", 0))
    try:
        resolve_robot(args)
        check_renderer_env()
        check_log_outputs(args)
        limit_blas_threads()
        return args.func(args)
    except PegbotError as e:  # every package's errors: their line and their exit status
        print(f"pegbot {args.command}: error: {e}", file=sys.stderr)
        return e.exit_status
    except KeyboardInterrupt as e:
        print(interrupts.interrupted_line(args.command, e), file=sys.stderr)
        return interrupts.exit_status(e)
    except BrokenPipeError:
        # the reader of stdout went away (`pegbot ... --json | head -c 100`): as cat does,
        # stop quietly; stdout is pointed at /dev/null so the interpreter's own flush is quiet
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return EXIT_BROKEN_PIPE


if __name__ == "__main__":
    sys.exit(main())
