"""`pegbot park`: the arm held at its park pose before power-off (rad)."""

from __future__ import annotations

from pegbot.commands._common import (
    EXIT_OK,
    bounded_float,
    emit,
    load_params,
    open_board,
    require_port,
)
from pegbot.commands.options import add_command, board_options, json_option


def cmd_park(args) -> int:
    from pegbot.robot_io.hardware.station import park_pose

    require_port(args)
    params = load_params(args)
    with open_board(args, params, start="park") as station:
        station.wait(args.hold)
        station.halt()
    q = park_pose(params)
    emit(
        {"park_q": q.tolist()},
        args.json,
        f"arm held at its park pose {[round(float(x), 4) for x in q]} rad on {args.port}",
    )
    return EXIT_OK


def register(sub) -> None:
    p = add_command(
        sub,
        "park",
        cmd_park,
        "hold the arm at its park pose (robot.toml arm.park_q, rad) before power-off",
        board_options(),
        json_option(),
    )
    p.add_argument(
        "--hold", type=bounded_float(0.0, 3600.0, "s"), default=1.0, help="how long to hold it (s, 0-3600)"
    )
