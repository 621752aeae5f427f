"""Firmware in the loop: the real firmware under simavr (`harness --lockstep`), the host's
own serial link, driver and hardware station, and the simulated robot, advanced together on
one clock, the simulator's (deterministic; not paced to the wall clock).

`EmulatedBoard` is the emulated Uno, run to a given emulated time with the bytes that reach
its UART; `FirmwareLoop` couples it to a `SimulatedStation`: the servos' setpoints are the
pulses of the emulated PCA9685's latched counts, the tracks' speed comes from the L298N's
pins, and waits on its clock advance both. `FirmwareLoop.open_port` is the far end of the
serial port that `SerialLink` opens (`EmulatedPort`, pyserial's surface); faults
(`Fault.parse("unplug@3.5")`) are injected on its clock: `unplug` (the port disappears; the
board, powered from the car, runs on), `reset` (a brown-out), `stall` (the sketch hangs),
`noise:RATE` (bytes corrupted at RATE per byte, both ways), and, for the camera,
`camera-timeout` and `camera-lost`.
"""

from __future__ import annotations

import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import serial

from pegbot.models.servo_codec import ServoCodec
from pegbot.robot_io.exceptions import EmulatorError
from pegbot.robot_io.firmware_loop.emulator import FIRMWARE_BAUD, build, current_build, make_vars, read_events
from pegbot.robot_io.hardware.drivers import Uno
from pegbot.robot_io.hardware.serial_link import SerialLink
from pegbot.robot_io.hardware.station import HardwareStation

CHUNK_S = 2e-3  # the longest step of the board: the plant's own step (s)
READ_CHUNK_S = 2.5e-4  # the board's step while the host waits for bytes (s): the wire's resolution
LISTEN_S = 0.02  # the judge's listeners run this often on the loop's clock (s)
PCA_OFF = 4096  # a channel's count when its output is off (no pulse)
FAULT_KINDS = ("unplug", "reset", "stall", "noise", "camera-timeout", "camera-lost")
STOCK_BOOT_DELAY_S = 1.0  # a stock Uno's optiboot after the reset that opening the port causes (s)


@dataclass(frozen=True)
class BoardState:
    """The board after a step: emulated time (s), the PCA9685 channels' latched OFF counts
    (channels 0-3; PCA_OFF: no pulse), the L298N pins (duty A, IN1, IN2, duty B, IN3, IN4),
    the resets so far and the bytes the firmware sent during the step."""

    t_s: float
    channel_counts: tuple[int, ...]
    motor_pins: tuple[int, ...]
    resets: int
    sent: bytes

    def track_duties(self) -> tuple[int, int]:
        """Signed PWM duty of each track (-255..255): the enable duty, forward when only the
        first input is high, backward when only the second is, 0 otherwise (brake or coast)."""
        out = []
        for duty, a, b in (self.motor_pins[0:3], self.motor_pins[3:6]):
            out.append(duty if a and not b else -duty if b and not a else 0)
        return out[0], out[1]


class EmulatedBoard:
    """pegbot-fw under the simavr harness in lockstep mode: emulated time advances only in
    `run_to`. `boot_delay_s` is the bootloader's wait after the reset that opening the port
    causes (s; default a stock Uno's); `log_path` the harness's event log."""

    def __init__(
        self,
        *,
        params=None,
        baud: int = FIRMWARE_BAUD,
        boot_delay_s: float = STOCK_BOOT_DELAY_S,
        log_path: Path | str | None = None,
        build_first: bool = True,
    ):
        variables = make_vars(params, baud)
        fw = build(variables) if build_first else current_build(variables)
        self._tmp = None
        if log_path is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="pegbot-firmware-loop-")
            log_path = Path(self._tmp.name) / "events.log"
        self.log_path = Path(log_path)
        args = [str(fw.harness), str(fw.elf), "--lockstep", "--log", str(self.log_path)]
        args += ["--boot-delay-ms", str(int(round(boot_delay_s * 1000)))]
        try:
            pipes = {"stdin": subprocess.PIPE, "stdout": subprocess.PIPE, "stderr": subprocess.PIPE}
            self.proc = subprocess.Popen(args, text=True, bufsize=1, **pipes)
        except OSError as e:
            raise EmulatorError(f"cannot start the simavr harness {fw.harness}: {e}") from None
        self.state = BoardState(0.0, (PCA_OFF,) * 4, (0,) * 6, 0, b"")

    def _call(self, line: str) -> BoardState:
        try:
            self.proc.stdin.write(line + "\n")
            self.proc.stdin.flush()
            reply = self.proc.stdout.readline()
        except (BrokenPipeError, OSError):
            reply = ""
        f = reply.split()
        if len(f) != 14 or f[0] != "DONE":
            err = self.proc.stderr.read() if self.proc.poll() is not None else reply
            raise EmulatorError(f"the emulated board stopped answering ({line.split()[0]}): {err.strip()}")
        ints = [int(x) for x in f[2:13]]
        sent = b"" if f[13] == "-" else bytes.fromhex(f[13])
        self.state = BoardState(int(f[1]) * 1e-6, tuple(ints[0:4]), tuple(ints[4:10]), ints[10], sent)
        return self.state

    def open(self, baud: int) -> BoardState:
        """The host opens the port at `baud`: the board resets (DTR) and boots."""
        return self._call(f"OPEN {int(baud)}")

    def set_baud(self, baud: int) -> BoardState:
        return self._call(f"BAUD {int(baud)}")

    def run_to(self, t_s: float, data: bytes = b"") -> BoardState:
        """Deliver `data` to the UART now (at the wire's rate) and run to emulated time `t_s`."""
        return self._call(f"RUN {int(round(t_s * 1e6))} {data.hex().upper() if data else '-'}")

    def fault(self, kind: str) -> BoardState:
        """`reset` (a brown-out) or `hang` (the sketch stops, interrupts off)."""
        return self._call(f"FAULT {kind}")

    def close(self) -> None:
        if self.proc.poll() is None:
            try:
                self.proc.stdin.write("QUIT\n")
                self.proc.stdin.flush()
                self.proc.wait(timeout=5)
            except (OSError, subprocess.TimeoutExpired):
                self.proc.kill()
        for f in (self.proc.stdin, self.proc.stdout, self.proc.stderr):
            try:
                f.close()
            except OSError:
                pass
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def events(self, kind: str | None = None) -> list[tuple[int, str, list[str]]]:
        """(t_us, kind, fields) of the harness's event log so far."""
        return read_events(self.log_path, kind)


@dataclass(frozen=True)
class Fault:
    """A fault injected at `t_s` (s on the loop's clock); `rate` is noise's corruption
    probability per byte."""

    kind: str
    t_s: float
    rate: float = 0.0

    @classmethod
    def parse(cls, text: str) -> Fault:
        """`KIND@T` (T in s) or `noise:RATE@T`; ValueError saying what is expected."""
        expect = f"expected KIND@T with KIND one of {', '.join(FAULT_KINDS)} (noise:RATE) and T in s"
        kind, at, t = text.partition("@")
        kind, _, rate = kind.partition(":")
        try:
            t_s = float(t)
            r = float(rate) if rate else 0.0
        except ValueError:
            raise ValueError(f"bad fault {text!r}: {expect}") from None
        if not at or kind not in FAULT_KINDS or not np.isfinite(t_s) or t_s < 0:
            raise ValueError(f"bad fault {text!r}: {expect}")
        if kind == "noise" and not 0 < r <= 0.5:
            raise ValueError(f"bad fault {text!r}: noise needs a corruption rate in (0, 0.5] per byte")
        if kind != "noise" and rate:
            raise ValueError(f"bad fault {text!r}: only noise takes a rate")
        return cls(kind, t_s, r)

    def __str__(self) -> str:
        return f"{self.kind}{f':{self.rate:g}' if self.kind == 'noise' else ''}@{self.t_s:g}"


class FirmwareLoop:
    """The emulated board and the simulated robot (`sim`, a SimulatedStation) on one clock.
    It is the host's clock (`now`, `sleep`, `stamp`), the opener of its serial port and its
    camera (`camera`); the simulated station's `listeners` (a judge's) run every LISTEN_S,
    as they do after each of its own waits. The plant is advanced lazily, to the
    board's time, whenever the board's outputs change (the new servo counts and track duties
    act from the end of the board's step that made them), a frame is read or a listener
    runs (`sync`). For the judge, `drive` keeps (t, track duties) at every change of the
    duties and `car` (t, car x (m)) at every sync."""

    def __init__(self, sim, board: EmulatedBoard, faults=(), seed: int = 0):
        self.sim, self.board = sim, board
        self.codec = ServoCodec.from_params(sim.params)
        self.motors = sim.params.motors
        self.faults = sorted(faults, key=lambda f: f.t_s)
        self.injected: list[dict] = []
        self.rng = np.random.default_rng(seed)
        self.noise_rate = 0.0
        self.unplugged = False
        self.camera_fault: str | None = None
        self.port: EmulatedPort | None = None
        self._tx = bytearray()
        self._rx = bytearray()
        self._counts = sim.command_echo().raw
        self._t = sim.time()
        self._outputs = (board.state.channel_counts, board.state.track_duties())
        self._v = 0.0
        self.listeners = sim.listeners
        self._next_listen = self._t + LISTEN_S
        self.drive: list[tuple[float, tuple[int, int]]] = [(self._t, self._outputs[1])]
        self.car: list[tuple[float, float]] = []
        self.camera = LoopCamera(self)

    # the clock
    def now(self) -> float:
        return self._t

    def sync(self) -> None:
        """Bring the simulated robot to the board's time."""
        if self.sim.time() < self._t:
            self.sim.simulator.AdvanceTo(self._t)
        self.car.append((self._t, self.sim.world.true_car_x(self.sim.context)))

    def stamp(self) -> float:
        return self.now()

    def sleep(self, dt: float) -> None:
        self.advance(dt)

    def advance(self, dt: float, chunk_s: float = CHUNK_S) -> None:
        """Run the board and the plant together for `dt` s, in steps of at most `chunk_s`."""
        end = self.now() + max(0.0, dt)
        while self.now() < end:
            t = self.now()
            self._step_to(end if end - t <= chunk_s * (1 + 1e-9) else t + chunk_s)

    def _inject(self) -> None:
        while self.faults and self.faults[0].t_s <= self.now() + 1e-12:
            f = self.faults.pop(0)
            self.injected.append({"kind": f.kind, "t_s": self.now(), "rate": f.rate})
            if f.kind == "unplug":
                self.unplugged = True
                self._tx.clear()
                self._rx.clear()
            elif f.kind == "reset":
                self.board.fault("reset")
            elif f.kind == "stall":
                self.board.fault("hang")
            elif f.kind == "noise":
                self.noise_rate = f.rate
            else:
                self.camera_fault = f.kind

    def _corrupt(self, data: bytes) -> bytes:
        if not self.noise_rate or not data:
            return data
        hit = self.rng.random(len(data)) < self.noise_rate
        if not hit.any():
            return data
        b = np.frombuffer(data, dtype=np.uint8).copy()
        b[hit] ^= (1 << self.rng.integers(0, 8, int(hit.sum()))).astype(np.uint8)
        return b.tobytes()

    def _step_to(self, t1: float) -> None:
        self._inject()
        data = b"" if self.unplugged else self._corrupt(bytes(self._tx))
        self._tx.clear()
        st = self.board.run_to(t1, data)
        self._t = t1
        if not self.unplugged and self.port is not None and not self.port.closed:
            self._rx += self._corrupt(st.sent)
        outputs = (st.channel_counts, st.track_duties())
        if outputs != self._outputs:
            self.sync()
            self._apply(outputs)
        if t1 >= self._next_listen - 1e-9:
            self._next_listen += LISTEN_S
            self.sync()
            for listener in self.listeners:
                listener()

    def _apply(self, outputs) -> None:
        channel_counts, duties = outputs
        if duties != self._outputs[1]:
            self.drive.append((self._t, duties))
        self._outputs = outputs
        counts = self.codec.from_channels(channel_counts)
        on = counts < PCA_OFF
        if on.any():  # a channel without pulses keeps its last setpoint in the simulation
            latched = np.where(on, counts, self._counts)
            if not np.array_equal(latched, self._counts):
                self._counts = latched
                self.sim.command_counts(latched)
        v = self.motors.pwm_to_speed(0.5 * (duties[0] + duties[1]))
        if v != self._v:
            self._v = v
            self.sim.command_base(v)

    # the far end of the serial port
    def open_port(self, port: str, baud: int, timeout_s: float) -> EmulatedPort:
        """What SerialLink's opener returns: opening resets the board (DTR)."""
        if self.unplugged:
            raise serial.SerialException(f"could not open port {port}: no such device (unplugged)")
        self._tx.clear()
        self._rx.clear()
        self.board.open(baud)
        self.port = EmulatedPort(self, baud, timeout_s)
        return self.port

    def close(self) -> None:
        self.board.close()


class EmulatedPort:
    """The serial port under firmware in the loop, with the surface of pyserial's `Serial`
    that SerialLink uses; a read waits on the loop's clock (the board and the plant run
    meanwhile); after an unplug every call raises SerialException, as pyserial's do."""

    def __init__(self, loop: FirmwareLoop, baud: int, timeout_s: float):
        self.loop, self._baud, self.timeout = loop, int(baud), timeout_s
        self.closed = False

    def _check(self) -> None:
        if self.loop.unplugged:
            raise serial.SerialException("device reports readiness to read but returned no data (unplugged)")
        if self.closed:
            raise serial.SerialException("port is closed")

    @property
    def baudrate(self) -> int:
        return self._baud

    @baudrate.setter
    def baudrate(self, baud: int) -> None:
        self._check()
        self._baud = int(baud)
        self.loop.board.set_baud(self._baud)

    def write(self, data: bytes) -> int:
        self._check()
        self.loop._tx += data
        return len(data)

    def readline(self) -> bytes:
        loop = self.loop
        deadline = loop.now() + self.timeout
        while True:
            self._check()
            i = loop._rx.find(b"\n")
            if i >= 0:
                line = bytes(loop._rx[: i + 1])
                del loop._rx[: i + 1]
                return line
            if loop.now() >= deadline - 1e-9:
                partial = bytes(loop._rx)
                loop._rx.clear()
                return partial
            loop.advance(min(READ_CHUNK_S, deadline - loop.now()), READ_CHUNK_S)

    def reset_input_buffer(self) -> None:
        self.loop._rx.clear()

    def close(self) -> None:
        self.closed = True


class LoopCamera:
    """The simulated camera as the hardware station's frame source: the frame of the
    current instant (depth rendered on first use). After a `camera-timeout` fault a read
    waits out its timeout on the loop's clock and gives nothing; after `camera-lost` it
    fails, as a RealSense whose USB link dropped does."""

    name = "simulated RealSense"

    def __init__(self, loop: FirmwareLoop):
        self.loop = loop

    def read(self, timeout_s: float = 1.0):
        self.loop._inject()
        if self.loop.camera_fault == "camera-timeout":
            self.loop.advance(timeout_s)
            return None
        if self.loop.camera_fault == "camera-lost":
            raise RuntimeError("No device connected")
        self.loop.sync()
        return self.loop.sim.read_frame()

    def close(self) -> None:
        pass


class FirmwareStation(HardwareStation):
    """The hardware station on a FirmwareLoop: the same host code as on the real robot, its
    clock the simulation's (`time()` is simulated time, as in the serial log)."""

    def __init__(self, board, params, camera, q0=None, *, loop: FirmwareLoop):
        self.loop = loop
        super().__init__(board, params, camera, q0)

    def time(self) -> float:
        return self.loop.now()


@dataclass
class EmulatedUno:
    """The host's Uno driver on pegbot-fw under simavr in lockstep with the simulated robot:
    the loop (its `camera` the simulated one, read through it), the driver on its serial
    link, and the station class that runs on the loop's clock."""

    loop: FirmwareLoop
    driver: Uno
    station_cls: type = FirmwareStation

    def close(self) -> None:
        """Close the host's link, then the emulated board."""
        try:
            self.driver.close()
        finally:
            self.loop.close()


def emulated_uno(
    sim, params, faults=(), boot_delay_s: float | None = None, seed: int = 0, timeout_s: float = 0.1,
    serial_log=None,
) -> EmulatedUno:  # fmt: skip
    """pegbot-fw (built for `params`) under simavr driving the simulated station `sim`, with
    `faults` injected on its wire and `boot_delay_s` its bootloader's wait (s, default the
    stock one); the host's driver on it waits `timeout_s` (s) for a reply and writes every
    line to `serial_log`."""
    boot = STOCK_BOOT_DELAY_S if boot_delay_s is None else boot_delay_s
    loop = FirmwareLoop(sim, EmulatedBoard(params=params, boot_delay_s=boot), faults, seed=seed)
    try:
        link = SerialLink(
            "emulated-uno", timeout_s=timeout_s, log_path=serial_log, clock=loop, opener=loop.open_port
        )
    except BaseException:
        loop.close()
        raise
    return EmulatedUno(loop, Uno(link, params))


__all__ = [
    "EmulatedUno",
    "emulated_uno",
    "BoardState",
    "Fault",
    "FirmwareLoop",
    "FirmwareStation",
    "EmulatedBoard",
    "LoopCamera",
    "EmulatedPort",
]
