"""The command line's house: every command takes --robot, the shared options are declared
once, no command function runs over MAX_FUNCTION_LINES, and `pegbot robots` lists the
packaged robot with its parts' kinds."""

import argparse
import ast
import json
import re
from pathlib import Path

from pegbot.cli import build_parser
from pegbot.models.params import PACKAGED_ROBOT
from tests.conftest import run_pegbot

COMMANDS_DIR = Path(__file__).resolve().parents[3] / "pegbot" / "commands"
MAX_FUNCTION_LINES = 60


def leaf_parsers(parser: argparse.ArgumentParser, path=()):
    """(path, parser) of every command that runs something (subcommand groups walked)."""
    subs = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    if parser.get_default("func") is not None:
        yield path, parser
    for action in subs:
        for name, child in action.choices.items():
            yield from leaf_parsers(child, (*path, name))


def test_every_command_takes_robot_and_params():
    commands = list(leaf_parsers(build_parser()))
    assert len(commands) >= 25
    for path, parser in commands:
        flags = {s for a in parser._actions for s in a.option_strings}
        assert {"--robot", "--params", "--calibration", "--id"} <= flags, path


def test_the_shared_options_are_declared_once():
    source = "\n".join(p.read_text() for p in COMMANDS_DIR.glob("*.py"))
    for flag in ("--json", "--robot", "--timeout", "--serial-log"):
        assert len(re.findall(rf'"{flag}"', source)) == 1, flag
    # cli.main turns every error into its line; a command catches a device error only to act
    # on it: stop the car (run), park the arm (calibrate arm), say the watchdog stopped the
    # tracks (drive), tell the emulator's failure from the run's (sim)
    assert len(re.findall(r"except device_errors\(\)", source)) == 4


def test_no_command_function_is_long():
    long = []
    for path in COMMANDS_DIR.glob("*.py"):
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.FunctionDef) and node.end_lineno - node.lineno + 1 > MAX_FUNCTION_LINES:
                long.append(f"{path.name}:{node.name} {node.end_lineno - node.lineno + 1} lines")
    assert long == []


def test_robots_lists_the_packaged_robot_and_its_parts():
    r = run_pegbot("robots", "--json", timeout=120)
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    robot = next(x for x in data["robots"] if x["name"] == PACKAGED_ROBOT)
    kinds = {p["role"]: p["kind"] for p in robot["parts"]}
    assert kinds == {"actuators": "mg996r-pca9685", "base": "tracks-l298n", "camera": "d435i"}
    assert {k["name"] for k in data["part_kinds"]} >= set(kinds.values())
    assert all("simulated" in p["supplies"] for p in robot["parts"])
    model = json.loads(run_pegbot("model", "--robot", PACKAGED_ROBOT, "--json", timeout=120).stdout)
    assert model["parts"] == kinds and model["robot_name"] == PACKAGED_ROBOT
