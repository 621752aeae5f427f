"""`pegbot robots`: the packaged robots, each a folder, and the kinds of their parts."""

from __future__ import annotations

from pegbot.commands._common import EXIT_OK, emit
from pegbot.commands.options import add_command, json_option


def robot_entry(name: str) -> dict:
    """A packaged robot's name, robot.toml and parts: each part's role, kind, what the kind
    is and supplies, and the board it is driven through."""
    from pegbot.models.robot_folders import load_robot
    from pegbot.robot_io.parts import robot_parts

    params = load_robot(name)
    parts = [
        {
            "role": role,
            "kind": kind.name,
            "summary": kind.summary,
            "board": kind.board,
            "units": kind.units or None,
            "tables": list(kind.tables),
            "supplies": kind.supplies(),
            "calibration": list(kind.calibration),
        }
        for role, kind in robot_parts(params).items()
    ]
    return {
        "name": params.name,
        "robot_toml": str(params.file),
        "joints": list(params.joint_names),
        "parts": parts,
    }


def cmd_robots(args) -> int:
    from pegbot.models.params import PACKAGED_ROBOT
    from pegbot.models.robot_folders import packaged_robots
    from pegbot.robot_io.parts import part_kinds

    robots = [robot_entry(n) for n in packaged_robots()]
    kinds = [{"name": k.name, "role": k.role, "summary": k.summary} for k in part_kinds()]
    lines = []
    for r in robots:
        default = " (the default)" if r["name"] == PACKAGED_ROBOT else ""
        lines.append(f"{r['name']}{default}: {r['robot_toml']}")
        lines += [f"  {p['role']:<9} {p['kind']:<16} {p['summary']}" for p in r["parts"]]
    lines.append("part kinds: " + ", ".join(f"{k['name']} ({k['role']})" for k in kinds))
    lines.append("use one with --robot NAME; a robot of your own with --params DIR/robot.toml")
    emit({"robots": robots, "part_kinds": kinds}, args.json, "\n".join(lines))
    return EXIT_OK


def register(sub) -> None:
    add_command(sub, "robots", cmd_robots, "the packaged robots and the kinds of their parts", json_option())
