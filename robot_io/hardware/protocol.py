"""The host <-> Uno line protocol (robot_io/hardware/PROTOCOL.md): encoding, checksums, replies.

A command is `<seq> <CMD> [args]*XX\\n`, a reply `ACK <seq>[ payload]*XX\\n` or
`ERR <seq|?> <reason>*XX\\n`, with XX the XOR of every byte before '*', in hex.
"""

from __future__ import annotations

from dataclasses import dataclass

MAX_LINE = 64  # bytes, without the newline
PROTOCOL_VERSION = 3
FIRMWARE_NAME = "pegbot-fw"


class ProtocolError(ValueError):
    """A line that is not a valid reply (bad checksum, bad syntax)."""


def checksum(text: str) -> int:
    """XOR of the bytes of `text`."""
    x = 0
    for b in text.encode("ascii"):
        x ^= b
    return x


def encode(seq: int, cmd: str, *args: int) -> bytes:
    """One command line, newline included."""
    if not 0 <= seq <= 65535:
        raise ValueError(f"sequence number {seq} outside 0..65535")
    body = " ".join([str(seq), cmd, *(str(int(a)) for a in args)])
    line = f"{body}*{checksum(body):02X}\n"
    if len(line) - 1 > MAX_LINE:
        raise ValueError(f"line of {len(line) - 1} bytes exceeds {MAX_LINE}")
    return line.encode("ascii")


@dataclass(frozen=True)
class Reply:
    """A parsed reply: kind 'ACK' or 'ERR', sequence number (None for '?'), payload."""

    kind: str
    seq: int | None
    payload: str

    @property
    def ok(self) -> bool:
        return self.kind == "ACK"


def parse_reply(line: bytes | str) -> Reply:
    """Parse one reply line (with or without its newline)."""
    try:
        text = line.decode("ascii") if isinstance(line, bytes) else line
        text.encode("ascii")
    except UnicodeError:
        raise ProtocolError(f"not ASCII: {line!r}") from None
    text = text.rstrip("\r\n")
    body, star, cs = text.rpartition("*")
    if not star or len(cs) != 2:
        raise ProtocolError(f"no checksum in {text!r}")
    try:
        want = int(cs, 16)
    except ValueError:
        raise ProtocolError(f"bad checksum field in {text!r}") from None
    if checksum(body) != want:
        raise ProtocolError(f"checksum mismatch in {text!r}")
    parts = body.split(" ", 2)
    if len(parts) < 2 or parts[0] not in ("ACK", "ERR"):
        raise ProtocolError(f"not a reply: {text!r}")
    seq = None if parts[1] == "?" else int(parts[1])
    return Reply(parts[0], seq, parts[2] if len(parts) > 2 else "")


def parse_status(payload: str) -> dict:
    """`wd=0 err=NONE bad=3 ok=120` -> {"watchdog_tripped": False, "last_error": "NONE", ...}."""
    fields = dict(item.split("=", 1) for item in payload.split() if "=" in item)
    return {
        "watchdog_tripped": fields.get("wd") == "1",
        "last_error": fields.get("err", "?"),
        "bad_lines": int(fields.get("bad", -1)),
        "good_lines": int(fields.get("ok", -1)),
    }
