"""Protocol encoding and parsing (no device needed)."""

import pytest

from pegbot.robot_io.hardware.protocol import (
    MAX_LINE,
    ProtocolError,
    checksum,
    encode,
    parse_reply,
    parse_status,
)


def test_checksum_vectors():
    assert checksum("") == 0
    assert checksum("A") == 0x41
    assert encode(7, "HELLO") == b"7 HELLO*55\n"  # 0x37^0x20^0x48^0x45^0x4C^0x4C^0x4F
    assert encode(154, "S", 1500, 2152, 545, 1742) == b"154 S 1500 2152 545 1742*77\n"


def test_parse_reply():
    r = parse_reply(b"ACK 1 pegbot-fw 1*5E\n")
    assert r.ok and r.seq == 1 and r.payload == "pegbot-fw 1"
    r = parse_reply("ERR ? LONG*70")
    assert not r.ok and r.seq is None and r.payload == "LONG"
    for bad in (b"ACK 1 x*01\n", b"hello\n", b"NAK 1*0A\n", b"ACK 1*ZZ\n"):
        with pytest.raises(ProtocolError):
            parse_reply(bad)


def test_limits():
    with pytest.raises(ValueError):
        encode(70000, "Q")
    with pytest.raises(ValueError):
        encode(1, "S" * MAX_LINE)


def test_status():
    assert parse_status("wd=1 err=RANGE bad=3 ok=10") == {
        "watchdog_tripped": True,
        "last_error": "RANGE",
        "bad_lines": 3,
        "good_lines": 10,
    }


def test_every_single_bit_flip_of_a_reply_is_a_protocol_error():
    """A corrupted byte (a flipped bit, the high bit set: the wire's noise) never parses into
    another reply, and never raises anything but ProtocolError (a hex digit's case may flip:
    the same checksum)."""
    body = "ACK 154 pegbot-fw 3"
    good = f"{body}*{checksum(body):02X}\n".encode()
    reply = parse_reply(good)
    for i in range(len(good) - 1):  # the newline ends the line: flipping it leaves no line
        for bit in range(8):
            bad = bytearray(good)
            bad[i] ^= 1 << bit
            try:
                assert parse_reply(bytes(bad)) == reply, bytes(bad)
            except ProtocolError:
                pass
