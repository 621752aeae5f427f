"""The serial link to the Uno: pyserial, sequence numbers and checksums, a timeout on
every read, retries on a missing ACK, and a JSONL log of every line."""

from __future__ import annotations

import json
from collections import deque
from pathlib import Path

import serial
import serial.tools.list_ports

from pegbot.robot_io.clock import WALL, Clock
from pegbot.robot_io.exceptions import (
    DeviceLostError,
    DeviceRejectedError,
    DeviceResetError,
    DeviceTimeoutError,
    LinkNoiseError,
    PortNotFoundError,
)
from pegbot.robot_io.hardware.protocol import ProtocolError, encode, parse_reply

# The rates the host tries, fastest first (baud): pegbot-fw's default, then the rate of
# boards flashed before it (and of USB bridges that cannot do 1,000,000).
BAUDS = (1_000_000, 115_200)


# a line the port has not taken within this (s) is a lost device. Not the reply timeout:
# pyserial's write checks its deadline after the write returns, so a host thread holding
# the GIL (the recorder compressing a frame) made a written line count as a timeout
WRITE_TIMEOUT_S = 1.0


def _pyserial_open(port: str, baud: int, timeout_s: float) -> serial.Serial:
    return serial.Serial(port, baud, timeout=timeout_s, write_timeout=max(timeout_s, WRITE_TIMEOUT_S))


def available_ports() -> list[str]:
    return sorted(p.device for p in serial.tools.list_ports.comports())


# the transmission errors a retry cures: the board saw a corrupted line
TRANSMISSION_ERRORS = ("CHECKSUM", "SYNTAX", "LONG")
# after the newline that ends a partial line, the board's answer to it comes within a few
# line times (a 30-byte line is 0.3 ms at 1,000,000 baud; USB adds 1-4 ms)
REPLY_GRACE_S = 0.01
CORRUPTED = object()  # _read_reply's answer for a garbled reply or an ERR ?
# a corrupted exchange shows the board answering: retried this many times beyond `retries`
CORRUPTION_RETRIES = 6
# a line whose exchanges come back corrupted more often than this, over the last window of
# commands, is too noisy to time servo frames on (a clean USB cable: none; one flipped bit
# in a thousand bytes: 3%)
NOISE_WINDOW = 200
NOISE_MAX_SHARE = 0.10


class LineLog:
    """Every line sent and received, one JSON object per line: {"t", "dir", "line"}, t on
    the link's clock (`Clock.stamp`: s since the epoch on the real robot, s of simulated
    time under firmware in the loop)."""

    def __init__(self, path: Path | str | None, clock: Clock = WALL):
        if path:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
        self._f = open(path, "a", buffering=1) if path else None  # noqa: SIM115
        self.clock = clock
        self.listeners: list = []  # each called with every record, file or not

    def write(self, direction: str, data: bytes) -> None:
        if self._f is None and not self.listeners:
            return
        rec = {
            "t": self.clock.stamp(),
            "dir": direction,
            "line": data.decode("ascii", "replace").rstrip("\n"),
        }
        if self._f is not None:
            self._f.write(json.dumps(rec) + "\n")
        for listener in self.listeners:
            listener(rec)

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None


class SerialLink:
    """One device on one port. `command()` sends a line and returns its ACK's payload; a
    missing or garbled reply, or the board's ERR for a corrupted line, is retried (counted in
    `stats`). `opener(port, baud, timeout_s)` opens the port (default: pyserial) and `clock`
    times every reply (default: the wall clock); firmware in the loop passes its own."""

    def __init__(
        self,
        port: str,
        *,
        timeout_s: float = 0.1,
        retries: int = 3,
        log_path: Path | str | None = None,
        bauds: tuple[int, ...] = BAUDS,
        clock: Clock = WALL,
        opener=None,
    ):
        if not bauds or any(int(b) <= 0 for b in bauds):
            raise ValueError(f"bauds must be positive rates (baud), got {bauds!r}")
        self.port, self.timeout_s, self.retries = port, timeout_s, retries
        self.bauds = tuple(int(b) for b in bauds)
        self.baud = self.bauds[0]
        self.clock = clock
        self._opener = opener or _pyserial_open
        self.log = LineLog(log_path, clock)
        self.seq = 0
        self.bytes_sent = 0
        self.stats = {"lines": 0, "errors": 0, "retries": 0}
        self._corrupted = deque(maxlen=NOISE_WINDOW)  # per command: did its exchange corrupt
        self.ser: serial.Serial | None = None
        self.open()

    def open(self) -> None:
        try:
            self.ser = self._opener(self.port, self.baud, self.timeout_s)
        except (serial.SerialException, OSError) as e:
            raise PortNotFoundError(self.port, available_ports(), f"cannot be opened ({e})") from None

    def set_baud(self, baud: int) -> None:
        """Talk at another rate (baud) from now on, on the open port."""
        try:
            self.ser.baudrate = int(baud)
        except (serial.SerialException, OSError, ValueError) as e:
            raise DeviceLostError(self.port, f"cannot set {baud} baud: {e}") from None
        self.baud = int(baud)
        self.ser.reset_input_buffer()

    def close_port(self) -> None:
        if self.ser is not None:
            try:
                self.ser.close()
            except (serial.SerialException, OSError):
                pass
            self.ser = None

    def close(self) -> None:
        self.close_port()
        self.log.close()

    def _next_seq(self) -> int:
        self.seq = (self.seq + 1) % 65536
        return self.seq

    def _write(self, data: bytes) -> None:
        try:
            self.ser.write(data)
        except (serial.SerialException, OSError) as e:
            raise DeviceLostError(self.port, str(e)) from None
        self.bytes_sent += len(data)
        self.stats["lines"] += 1
        self.log.write("tx", data)

    def _read_reply(self, seq: int, deadline: float, heard: list[str]):
        """The reply to line `seq` before `deadline` (s on the link's clock); CORRUPTED for a
        garbled reply or an `ERR ?` (the board could not read some line's number: most
        likely this one's, the only line out); None for silence. A reply to another number
        (a retried line's late ACK) is discarded. What else came back goes to `heard`."""
        while self.clock.now() < deadline:
            try:
                raw = self.ser.readline()
            except (serial.SerialException, OSError) as e:
                raise DeviceLostError(self.port, str(e)) from None
            if not raw:
                continue
            self.log.write("rx", raw)
            try:
                reply = parse_reply(raw)
            except ProtocolError:
                self.stats["errors"] += 1
                heard.append("a garbled reply")
                return CORRUPTED
            if reply.seq == seq:
                return reply
            if reply.seq is None and not reply.ok:
                self.stats["errors"] += 1
                heard.append(f"ERR ? {reply.payload}")
                return CORRUPTED
            heard.append(f"a reply to line {reply.seq}")
        return None

    def command(self, cmd: str, *args: int) -> str:
        """Send `cmd args` and return its ACK's payload. Every attempt keeps the line's
        sequence number, so a retry after a corrupted exchange goes at once: whichever
        reply to that number comes first answers it, a later one is discarded. Silence is
        retried `retries` times in all, each after a newline that ends whatever partial
        line the board holds (a line whose newline the noise took); a corrupted exchange
        (a garbled reply, an `ERR ?`, the board's ERR for a garbled line) proves the board
        is there and is retried up to `CORRUPTION_RETRIES` times more."""
        seq = self._next_seq()
        line = encode(seq, cmd, *args)
        heard: list[str] = []
        silent = corrupted = 0
        while silent < self.retries and corrupted <= CORRUPTION_RETRIES:
            if silent or corrupted:
                self.stats["retries"] += 1
            self._write(line)
            reply = self._read_reply(seq, self.clock.now() + self.timeout_s, heard)
            if reply is None:
                silent += 1
                self._write(b"\n")  # end a partial line; its answer, or a late own reply, comes now
                reply = self._read_reply(seq, self.clock.now() + REPLY_GRACE_S, heard)
                if reply is None or reply is CORRUPTED:
                    continue
            if reply is CORRUPTED:
                corrupted += 1
                continue
            if not reply.ok:
                reason = reply.payload.split(" ", 1)[0]
                if reason == "RESET":
                    raise DeviceResetError(self.port, line.decode().strip())
                if reason in TRANSMISSION_ERRORS:
                    self.stats["errors"] += 1
                    heard.append(f"ERR {seq} {reply.payload}")
                    corrupted += 1
                    continue
                raise DeviceRejectedError(line.decode().strip(), reply.payload)
            self._note_exchange(bool(silent or corrupted))
            return reply.payload
        raise DeviceTimeoutError(
            self.port, line.decode().strip(), silent + corrupted, self.timeout_s, self.baud, heard=heard
        )

    def _note_exchange(self, corrupted: bool) -> None:
        """Keep the last NOISE_WINDOW commands' outcome; a share of corrupted exchanges
        above NOISE_MAX_SHARE raises LinkNoiseError."""
        self._corrupted.append(corrupted)
        if len(self._corrupted) == NOISE_WINDOW:
            n = sum(self._corrupted)
            if n > NOISE_MAX_SHARE * NOISE_WINDOW:
                self._corrupted.clear()
                raise LinkNoiseError(self.port, n, NOISE_WINDOW, NOISE_MAX_SHARE)

    def send_raw(self, data: bytes) -> None:
        """Write bytes as they are (tests and fuzzing)."""
        self._write(data)

    def read_line(self, timeout_s: float | None = None) -> bytes:
        deadline = self.clock.now() + (self.timeout_s if timeout_s is None else timeout_s)
        while self.clock.now() < deadline:
            try:
                raw = self.ser.readline()
            except (serial.SerialException, OSError) as e:
                raise DeviceLostError(self.port, str(e)) from None
            if raw:
                self.log.write("rx", raw)
                return raw
        return b""
