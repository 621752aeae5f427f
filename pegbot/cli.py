"""The `pegbot` command line. Units: m, rad, s (degrees only with --degrees)."""

from __future__ import annotations

import argparse
import os
import re
import sys
from collections.abc import Sequence

from pegbot.blas_threads import limit_blas_threads
from pegbot.commands import (
    calibrate,
    demo,
    design,
    detect,
    evaluate,
    jog,
    kinematics,
    plan,
    recording,
    robot,
    robots,
    sim,
)
from pegbot.commands._common import (
    EXIT_USAGE,
    check_log_outputs,
    check_renderer_env,
    resolve_robot,
)
from pegbot.models.exceptions import PegbotError

EXIT_BROKEN_PIPE = 141  # 128 + SIGPIPE, what a shell reports for a command killed by it


class _Formatter(argparse.HelpFormatter):
    """Help that shows each option's default where its text does not say it already."""

    def _get_help_string(self, action):
        text = action.help or ""
        shown = action.default not in (None, False, argparse.SUPPRESS) and not action.option_strings == []
        if shown and "default" not in text and "%(default)" not in text:
            text += " (default: %(default)s)"
        return text


class _Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit status 2, and defaults in the help."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", _Formatter)
        super().__init__(*args, **kwargs)

    def add_argument(self, *args, **kwargs):
        """An option that takes a number and names no metavar gets its unit's: S, M, RAD, US."""
        if (
            "metavar" not in kwargs
            and kwargs.get("type") not in (None, str)
            and args
            and args[0].startswith("--")
        ):
            unit = re.search(r"\((s|m|rad|us|px|count)\b", kwargs.get("help") or "")
            if unit:
                kwargs["metavar"] = {"count": "N"}.get(unit.group(1), unit.group(1).upper())
        return super().add_argument(*args, **kwargs)

    def error(self, message: str) -> None:  # noqa: D102
        sys.stderr.write(f"{self.prog}: error: {message}\n")
        raise SystemExit(EXIT_USAGE)


def version_line() -> str:
    """pegbot's version and the Python and Drake it runs on (without importing Drake)."""
    from importlib.metadata import PackageNotFoundError, version

    from pegbot import __version__

    try:
        drake = version("drake")
    except PackageNotFoundError:
        drake = "not installed"
    return f"pegbot {__version__} (Python {sys.version.split()[0]}, Drake {drake})"


# the subcommands in the order `pegbot --help` lists them
COMMAND_GROUPS = (
    robots,
    kinematics,
    plan,
    design,
    detect,
    sim,
    robot,
    jog,
    calibrate,
    evaluate,
    recording,
    demo,
)


def build_parser() -> argparse.ArgumentParser:
    common = _Parser(add_help=False)
    common.add_argument(
        "--robot",
        metavar="NAME",
        help="a packaged robot by name (`pegbot robots` lists them; default: tracked4r)",
    )
    common.add_argument(
        "--params",
        metavar="ROBOT.toml",
        help="a robot of your own: its robot.toml (SI units; instead of --robot)",
    )
    common.add_argument(
        "--calibration",
        metavar="FILE",
        help="calibration overlay of robot.toml (rad, m, us; 'none': read none, and calibrate writes "
        "nothing without --out; default: $PEGBOT_CALIBRATION, else the robot's own, "
        "~/.config/pegbot/calibration/ROBOT/ID.toml, sim/ID.toml in simulation, when present)",
    )
    common.add_argument(
        "--id",
        metavar="ID",
        help="which of the robot's calibrations to read and write (a name: letters, digits, _ - .; "
        "default: default)",
    )
    parser = _Parser(
        prog="pegbot",
        description="Model-based peg-in-hole for a tracked car with a 4-joint servo arm. Units: m, rad, s.",
    )
    parser.add_argument("--version", action="version", version=version_line())
    sub = parser.add_subparsers(dest="command", required=True, parser_class=_Parser, metavar="COMMAND")
    for group in COMMAND_GROUPS:
        group.register(sub, common)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    from pegbot import interrupts

    interrupts.install()
    try:
        args = build_parser().parse_args(argv)
    except KeyboardInterrupt as e:
        return interrupts.exit_status(e)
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
