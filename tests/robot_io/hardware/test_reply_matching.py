"""The serial link pairs replies with lines by sequence number: a reply to another line is
discarded, a garbled reply or an `ERR ?` does not end the wait, a retry keeps its number,
and a link that gives up says what came back. A scripted board on a simulated clock."""

import pytest

from pegbot.robot_io.exceptions import DeviceTimeoutError, LinkNoiseError, RobotIOError
from pegbot.robot_io.hardware.protocol import checksum
from pegbot.robot_io.hardware.serial_link import (
    CORRUPTION_RETRIES,
    NOISE_MAX_SHARE,
    NOISE_WINDOW,
    REPLY_GRACE_S,
    SerialLink,
)

TIMEOUT_S = 0.1
READ_STEP_S = 0.001  # simulated time a readline with nothing to read takes


def reply(kind: str, seq, payload: str = "") -> bytes:
    body = " ".join(x for x in (kind, str(seq), payload) if x)
    return f"{body}*{checksum(body):02X}\n".encode()


class SimClock:
    def __init__(self):
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep(self, dt: float) -> None:
        self.t += max(dt, 0.0)

    def stamp(self) -> float:
        return self.t


class ScriptedPort:
    """A port whose board answers each written line with `script(line_number, seq)`: a
    list of (delay_s, reply bytes); a bare newline (the link ending a partial line) is
    `script(line_number, None)`."""

    def __init__(self, clock: SimClock, script):
        self.clock, self.script = clock, script
        self.written: list[bytes] = []
        self.pending: list[tuple[float, bytes]] = []

    def write(self, data: bytes) -> int:
        self.written.append(data)
        seq = None if data == b"\n" else int(data.split(b" ", 1)[0])
        for delay, line in self.script(len(self.written) - 1, seq):
            self.pending.append((self.clock.t + delay, line))
        self.pending.sort(key=lambda p: p[0])
        return len(data)

    def readline(self) -> bytes:
        if self.pending and self.pending[0][0] <= self.clock.t:
            return self.pending.pop(0)[1]
        self.clock.t += READ_STEP_S
        return b""

    def close(self) -> None:
        pass


def link_with(script) -> tuple[SerialLink, ScriptedPort, SimClock]:
    clock = SimClock()
    port = ScriptedPort(clock, script)
    link = SerialLink("scripted", timeout_s=TIMEOUT_S, clock=clock, opener=lambda *a: port)
    return link, port, clock


def sent_seqs(port: ScriptedPort) -> list[int]:
    """The sequence numbers of the lines sent, newlines that end a partial line left out."""
    return [int(w.split(b" ", 1)[0]) for w in port.written if w != b"\n"]


def answers(reply_to_line):
    """A script that gives bare newlines no answer and lines `reply_to_line(n, seq)`."""
    return lambda n, seq: [] if seq is None else reply_to_line(n, seq)


def test_a_reply_to_another_line_is_discarded_and_the_own_reply_taken():
    """Line 1's ACK comes late, during line 2's wait: line 2 takes its own ACK, not it."""

    def script(n, seq):
        if n == 0:
            return [(TIMEOUT_S * 1.5, reply("ACK", seq, "first"))]  # after line 1 gave up waiting
        return [(0.002, reply("ACK", seq, f"line {seq}"))]

    link, port, _ = link_with(answers(script))
    assert link.command("PING") == "line 1"  # the retry's ACK; the first attempt's was late
    assert link.command("PING") == "line 2"  # the late ACK of line 1 arrives now: not taken
    assert sent_seqs(port) == [1, 1, 2]


def test_a_stray_err_question_mark_does_not_answer_the_line():
    """A fragment of noise reads as a line without a number (`ERR ? SYNTAX`): the line goes
    again at once under its number; the first ACK of that number answers it, and the
    second, arriving during the next command, is discarded there."""

    def script(n, seq):
        if n == 0:
            return [(0.001, reply("ERR", "?", "SYNTAX")), (0.0015, reply("ACK", seq, "first"))]
        return [(0.001, reply("ACK", seq, f"line {seq}"))]

    link, port, clock = link_with(answers(script))
    assert link.command("PING") == "first"
    assert sent_seqs(port) == [1, 1] and link.stats["retries"] == 1 and link.stats["errors"] == 1
    assert clock.t < 0.01  # no timeout waited
    assert link.command("PING") == "line 2"


def test_a_garbled_reply_is_retried_at_once_under_the_same_number():
    def script(n, seq):
        if n == 0:
            return [(0.001, b"ACK 1 o\x6bx*00\n")]  # its checksum fails
        return [(0.001, reply("ACK", seq, "ok"))]

    link, port, clock = link_with(answers(script))
    assert link.command("PING") == "ok"
    assert sent_seqs(port) == [1, 1]
    assert clock.t < 0.002 + 3 * READ_STEP_S  # at once, not after a timeout


def test_the_boards_checksum_error_for_the_line_is_retried_at_once():
    def script(n, seq):
        return [(0.001, reply("ERR", seq, "CHECKSUM"))] if n == 0 else [(0.001, reply("ACK", seq))]

    link, port, clock = link_with(script)
    assert link.command("PING") == ""
    assert sent_seqs(port) == [1, 1] and clock.t < 0.01


def test_a_line_whose_newline_was_lost_is_ended_and_sent_again():
    """Noise turned the line's newline into another byte: the board holds a partial line
    and says nothing. After the timeout the link sends a newline (the board answers the
    partial line with an error under its number) and then the line again."""

    def script(n, seq):
        if n == 0:
            return []  # the line is still in the board's buffer
        if seq is None:
            return [(0.001, reply("ERR", 1, "CHECKSUM"))]
        return [(0.001, reply("ACK", seq, "ok"))]

    link, port, _ = link_with(script)
    assert link.command("PING") == "ok"
    assert port.written[1] == b"\n" and sent_seqs(port) == [1, 1]


def test_a_noisy_exchange_is_retried_beyond_the_silent_retries():
    """Two garbled replies and a checksum error: the board is there, the line goes again."""

    def script(n, seq):
        if n < 2:
            return [(0.001, b"ACK 1 y*00\n")]
        if n == 2:
            return [(0.001, reply("ERR", seq, "CHECKSUM"))]
        return [(0.001, reply("ACK", seq, "ok"))]

    link, port, _ = link_with(answers(script))
    assert link.command("PING") == "ok"
    assert sent_seqs(port) == [1, 1, 1, 1] and link.retries == 3


def test_a_link_that_gives_up_says_what_came_back():
    def script(n, seq):
        return [(0.001, reply("ERR", "?", "SYNTAX")), (0.002, b"\xff\xfe garbage\n")]

    link, port, _ = link_with(answers(script))
    with pytest.raises(DeviceTimeoutError) as info:
        link.command("S", 300, 300, 300, 300)
    msg = str(info.value)
    assert "ERR ? SYNTAX" in msg and "a garbled reply" in msg and "noise" in msg
    assert info.value.heard and sent_seqs(port) == [1] * (CORRUPTION_RETRIES + 1)
    assert "\n" not in msg


def test_a_silent_board_still_gets_the_power_and_flash_hint():
    link, port, clock = link_with(lambda n, seq: [])
    with pytest.raises(DeviceTimeoutError, match="powered and flashed"):
        link.command("PING")
    assert sent_seqs(port) == [1, 1, 1]
    assert clock.t < 3 * (TIMEOUT_S + REPLY_GRACE_S) + 10 * READ_STEP_S


def test_a_line_corrupting_too_many_exchanges_is_stopped_with_a_message_naming_the_noise():
    """One exchange in four garbled: within the window the link stops with LinkNoiseError
    (a RobotIOError: exit 4 and the car stopped); one in fifty: it never does."""

    def every(k):
        def script(n, seq):
            first = seq not in seen
            seen.add(seq)
            if first and seq % k == 0:
                return [(0.001, reply("ERR", seq, "CHECKSUM"))]
            return [(0.001, reply("ACK", seq))]

        seen: set = set()
        return answers(script)

    link, _, _ = link_with(every(4))
    with pytest.raises(LinkNoiseError, match="noisy") as info:
        for _ in range(NOISE_WINDOW):
            link.command("PING")
    assert isinstance(info.value, RobotIOError) and info.value.corrupted > NOISE_MAX_SHARE * NOISE_WINDOW
    link, _, _ = link_with(every(50))
    for _ in range(3 * NOISE_WINDOW):
        link.command("PING")
