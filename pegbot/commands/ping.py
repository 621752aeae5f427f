"""`pegbot ping`: the handshake with the board: its firmware, protocol and status."""

from __future__ import annotations

from pegbot.commands._common import (
    EXIT_OK,
    emit,
    load_params,
    open_board,
    require_port,
)
from pegbot.commands.options import add_command, board_options, json_option


def cmd_ping(args) -> int:
    require_port(args)
    params = load_params(args)
    handle = open_board(args, params, start=None)
    try:
        hello = handle.board.connect()
        status = handle.board.status()
    finally:
        handle.close()
    data = {"firmware": hello["firmware"], "protocol": hello["protocol"], "status": status}
    text = (
        f"{hello['firmware']} protocol {hello['protocol']} on {args.port}\n"
        f"  watchdog {'tripped (the tracks were stopped)' if status['watchdog_tripped'] else 'not tripped'}; "
        f"lines: {status['good_lines']} good, {status['bad_lines']} bad; last error {status['last_error']}"
    )
    emit(data, args.json, text)
    return EXIT_OK


def register(sub) -> None:
    add_command(
        sub,
        "ping",
        cmd_ping,
        "handshake with the board: firmware, protocol version, status",
        board_options(),
        json_option(),
    )
