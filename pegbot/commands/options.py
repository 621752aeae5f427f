"""The command line's parser and the option groups the commands share, each declared once:
the robot (`--robot`, `--params`, `--calibration`, `--id`), the board (`--port`,
`--timeout`, `--serial-log`), `--json`, the final approach; and a config's fields turned
into options (`add_config_options`, `config_from_args`)."""

from __future__ import annotations

import argparse
import dataclasses
import re
import sys
from functools import cache

from pegbot.commands._common import bounded_float, reply_timeout
from pegbot.models.exceptions import EXIT_USAGE


class Formatter(argparse.HelpFormatter):
    """Help that shows each option's default where its text does not say it already."""

    def _get_help_string(self, action):
        text = action.help or ""
        shown = action.default not in (None, False, argparse.SUPPRESS) and not action.option_strings == []
        if shown and "default" not in text and "%(default)" not in text:
            text += " (default: %(default)s)"
        return text


class Parser(argparse.ArgumentParser):
    """argparse with one-line errors and exit status 2, and defaults in the help."""

    def __init__(self, *args, **kwargs):
        kwargs.setdefault("formatter_class", Formatter)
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


@cache
def robot_options() -> Parser:
    """Which robot, and which of its calibrations: every command takes these."""
    p = Parser(add_help=False)
    p.add_argument(
        "--robot",
        metavar="NAME",
        help="a packaged robot by name (`pegbot robots` lists them; default: tracked4r)",
    )
    p.add_argument(
        "--params",
        metavar="ROBOT.toml",
        help="a robot of your own: its robot.toml (SI units; instead of --robot)",
    )
    p.add_argument(
        "--calibration",
        metavar="FILE",
        help="calibration overlay of robot.toml (rad, m, us; 'none': read none, and calibrate writes "
        "nothing without --out; default: $PEGBOT_CALIBRATION, else the robot's own, "
        "~/.config/pegbot/calibration/ROBOT/ID.toml, sim/ID.toml in simulation, when present)",
    )
    p.add_argument(
        "--id",
        metavar="ID",
        help="which of the robot's calibrations to read and write (a name: letters, digits, _ - .; "
        "default: default)",
    )
    return p


@cache
def json_option() -> Parser:
    """--json: the result as one JSON object."""
    p = Parser(add_help=False)
    p.add_argument(
        "--json", action="store_true", help="print the result as one JSON object (SI units; docs/commands.md)"
    )
    return p


@cache
def serial_log_option() -> Parser:
    """--serial-log: every line on the wire, to a file (the real board's or an emulated one's)."""
    p = Parser(add_help=False)
    p.add_argument(
        "--serial-log",
        metavar="LINES.jsonl",
        help='every line sent and received, as it goes: {"t": s (since the epoch on the robot, of '
        'simulated time under --firmware), "dir": "tx"|"rx", "line"}',
    )
    return p


@cache
def board_options() -> Parser:
    """The board's port, a reply's timeout and the serial log: every command on the robot."""
    p = Parser(add_help=False, parents=[serial_log_option()])
    p.add_argument("--port", help="the board's serial port (/dev/ttyACM0, say), or the emulator's pty")
    p.add_argument("--timeout", type=reply_timeout, default=0.1, help="serial reply timeout per attempt (s)")
    return p


@cache
def sim_options() -> Parser:
    """--sim (the simulated robot instead of the board) and its --scenario."""
    p = Parser(add_help=False)
    p.add_argument("--sim", action="store_true", help="the simulated robot instead of the board")
    p.add_argument("--scenario", metavar="FILE", help="with --sim: the simulated world (TOML, m, rad)")
    return p


class _Deprecated(argparse.Action):
    """An option or value under its old name: taken as the new one, with a note on stderr."""

    def __init__(self, *args, new_values=None, **kwargs):
        self.new_values = new_values or {}
        super().__init__(*args, **kwargs)

    def __call__(self, parser, namespace, value, option_string=None):
        import sys

        new = self.new_values.get(value, value)
        if new != value or option_string != self.option_strings[0]:
            print(  # said while parsing, before -v or -q is known
                f"{parser.prog}: note: {option_string} {value} is now {self.option_strings[0]} {new} "
                "(the old name goes in pegbot 0.3)",
                file=sys.stderr,
            )
        setattr(namespace, self.dest, new)


@cache
def approach_options() -> Parser:
    """--approach (visual | open-loop; servo: visual's old name) and --visual-mode."""
    from pegbot.mission.config import APPROACHES, DEPRECATED_APPROACH

    p = Parser(add_help=False)
    p.add_argument(
        "--approach",
        choices=[*APPROACHES, *DEPRECATED_APPROACH],
        default="visual",
        action=_Deprecated,
        new_values=DEPRECATED_APPROACH,
        help="the final approach: visual (closed on the camera from the standoff) or open-loop",
    )
    p.add_argument(
        "--visual-mode",
        "--servo-mode",
        choices=["pbvs", "ibvs"],
        default="pbvs",
        action=_Deprecated,
        help="the visual approach's law: position- or image-based",
    )
    return p


@cache
def verbosity_options() -> Parser:
    """-v (info lines: each phase of a run as it goes; -vv debug, and Drake's own lines) and
    -q (errors only), on every command."""
    p = Parser(add_help=False)
    group = p.add_mutually_exclusive_group()
    group.add_argument("-v", "--verbose", action="count", default=0, help="say more: -v each step, -vv debug")
    group.add_argument("-q", "--quiet", action="store_true", help="say only errors (no notes or warnings)")
    return p


def add_command(sub, name: str, func, help: str, *groups: Parser, needs: str | None = None) -> Parser:
    """The subcommand `name` running `func`, with the robot's options, -v/-q and `groups`.
    What it needs of the robot's parts (`pegbot.stations.require_parts`, checked when the
    robot is loaded): `needs` ("simulated"), else the board's driver where it takes
    --port, or the simulated models under --sim."""
    p = sub.add_parser(name, parents=[robot_options(), verbosity_options(), *groups], help=help)
    if needs is None and board_options() in groups:
        needs = "sim-or-driver" if sim_options() in groups else "driver"
    p.set_defaults(func=func, needs=needs)
    return p


def add_config_options(p: Parser, cls) -> list[str]:
    """An option for each field of the dataclass `cls` whose metadata holds "cli" (its
    flag, help, and for a number its unit and bounds); returns their dests."""
    dests = []
    for f in dataclasses.fields(cls):
        cli = f.metadata.get("cli")
        if cli is None:
            continue
        kwargs = {"dest": f.name, "help": cli["help"]}
        if f.type in (bool, "bool"):
            kwargs["action"] = "store_true"
        elif "choices" in cli:
            kwargs |= {"choices": cli["choices"], "default": f.default}
        elif "max" in cli:
            kwargs |= {
                "type": bounded_float(cli.get("min", 0.0), cli["max"], cli["unit"]),
                "default": f.default,
            }
            kwargs["metavar"] = cli.get("metavar")
        else:
            kwargs |= {"type": int, "default": f.default}
        p.add_argument(
            cli["flag"], *cli.get("aliases", ()), **{k: v for k, v in kwargs.items() if v is not None}
        )
        dests.append(f.name)
    return dests


def config_from_args(cls, args, **given):
    """An instance of `cls` from the options `add_config_options` made, and `given`."""
    names = [f.name for f in dataclasses.fields(cls) if "cli" in f.metadata]
    return cls(**{n: getattr(args, n) for n in names} | given)
