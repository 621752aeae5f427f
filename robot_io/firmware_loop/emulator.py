"""Build the firmware and run it under the simavr harness, for users without a board and
for the tests: `with Emulator() as emu: SerialLink(emu.pty)`."""

from __future__ import annotations

import contextlib
import fcntl
import hashlib
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from pegbot.models.user_dirs import CACHE_ENV, cache_dir
from pegbot.robot_io.exceptions import EmulatorError
from pegbot.robot_io.hardware.serial_link import BAUDS

FIRMWARE_DIR = Path(__file__).resolve().parent.parent / "hardware" / "firmware"
NEEDS = "gcc-avr avr-libc arduino-core-avr libsimavr-dev libelf-dev pkg-config"
FIRMWARE_BAUD = BAUDS[0]  # the firmware's default rate (baud) is the one the host tries first


@dataclass(frozen=True)
class Build:
    """Where one build of the firmware sources lives: the sketch's ELF and the harness."""

    dir: Path

    @property
    def elf(self) -> Path:
        return self.dir / "firmware" / "pegbot_fw.elf"

    @property
    def hex(self) -> Path:
        """The image avrdude uploads (Intel HEX)."""
        return self.dir / "firmware" / "pegbot_fw.hex"

    @property
    def harness(self) -> Path:
        return self.dir / "emulator" / "harness"


def sources_digest() -> str:
    """SHA-256 of the firmware and harness sources (Makefiles included): one build per version."""
    h = hashlib.sha256()
    for f in sorted(FIRMWARE_DIR.rglob("*")):
        rel = f.relative_to(FIRMWARE_DIR)
        if f.is_file() and "build" not in rel.parts:
            h.update(str(rel).encode() + b"\0" + f.read_bytes())
    return h.hexdigest()


def make_vars(params=None, baud: int = FIRMWARE_BAUD) -> dict[str, int]:
    """The firmware Makefile's variables for a robot (`params`, default: the packaged
    robot.toml): its serial rate (baud), the PCA9685 prescale, the whole counts of the
    servos' safe pulse range, the slew limit per servo line (counts): the most the
    plan's speed limit moves any servo in one frame, rounded up, plus one count, and the
    motors' watchdog (ms)."""
    from pegbot.models import load_robot_params
    from pegbot.models.servo_codec import ServoCodec

    params = params or load_robot_params()
    codec = ServoCodec.from_params(params)
    return {
        "BAUD": int(baud),
        "PRESCALE": int(params.pca9685.prescale),
        "COUNT_MIN": int(codec.count_min.min()),
        "COUNT_MAX": int(codec.count_max.max()),
        "SLEW_COUNTS": slew_counts(params),
        "WATCHDOG_MS": int(round(params.motors.watchdog_s * 1000)),
    }


def slew_counts(params) -> int:
    """The firmware's slew limit (counts per servo line, one line a frame): the plan's speed
    limit (rad/s) over one PCA9685 frame, in counts of the steepest servo, rounded up, plus
    one for the rounding of each frame's counts."""
    import math

    tick_us = params.pca9685.tick_s * 1e6
    per_frame = params.velocity_limits() / params.pca9685.frame_hz  # rad
    steepest = max(abs(c.us_per_rad) for c in params.calibrations)
    return int(math.ceil(float(per_frame.max()) * steepest / tick_us)) + 1


def current_build(variables: dict[str, int] | None = None) -> Build:
    """The build of the sources as they are now with these Makefile variables (default:
    `make_vars()`); it may not exist yet."""
    variables = variables or make_vars()
    key = hashlib.sha256(repr(sorted(variables.items())).encode()).hexdigest()[:8]
    return Build(cache_dir() / f"firmware-{sources_digest()[:16]}-{key}")


@contextlib.contextmanager
def _space_free(folder: Path):
    """`folder`, or while it contains whitespace (make splits its recipes' words there) a
    symbolic link to it from a fresh folder under /tmp."""
    if not any(c.isspace() for c in str(folder)):
        yield folder
        return
    tmp = Path(tempfile.mkdtemp(prefix="pegbot-build-", dir="/tmp"))
    try:
        link = tmp / "build"
        link.symlink_to(folder, target_is_directory=True)
        yield link
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def build(variables: dict[str, int] | None = None, harness: bool = True) -> Build:
    """`make` the firmware (with these Makefile variables, default `make_vars()`) and, with
    `harness`, the simavr harness into the user cache (incremental); returns the build."""
    if shutil.which("avr-gcc") is None:
        raise EmulatorError(f"avr-gcc not found: apt-get install {NEEDS}")
    variables = variables or make_vars()
    out = current_build(variables)
    steps = ((FIRMWARE_DIR, out.elf.parent, "firmware"),)
    if harness:
        steps += ((FIRMWARE_DIR / "emulator", out.harness.parent, "simavr harness"),)
    try:
        out.dir.mkdir(parents=True, exist_ok=True)
        lock = open(out.dir / ".build.lock", "w")  # noqa: SIM115  (held for the build)
    except OSError as e:
        raise EmulatorError(f"cannot create {out.dir} for the build: {e}; set {CACHE_ENV}") from None
    with lock:  # one build at a time: a second process waits, then finds it done
        fcntl.flock(lock, fcntl.LOCK_EX)
        for src, dest, what in steps:
            try:
                dest.mkdir(parents=True, exist_ok=True)
            except OSError as e:
                raise EmulatorError(f"cannot create {dest} for the {what} build: {e}") from None
            with _space_free(dest) as build_dir:
                cmd = [
                    "make",
                    "-C",
                    str(src),
                    f"BUILD={build_dir}",
                    *(f"{k}={v}" for k, v in variables.items()),
                ]
                r = subprocess.run(cmd, capture_output=True, text=True)
            if r.returncode != 0:
                tail = (r.stderr or r.stdout).strip().splitlines()[-3:]
                raise EmulatorError(f"building the {what} failed: {' | '.join(tail)}; needs {NEEDS}")
    return out


class Emulator:
    """The firmware running under simavr: `pty` is the serial port, `log_path` the event log,
    `baud` the rate the firmware was built for (a host at another rate reads garbage), its
    PCA9685 figures those of `params` (default: the packaged robot.toml)."""

    def __init__(
        self,
        *,
        realtime: bool = True,
        log_path: Path | str | None = None,
        build_first: bool = True,
        baud: int = FIRMWARE_BAUD,
        params=None,
    ):
        variables = make_vars(params, baud)
        fw = build(variables) if build_first else current_build(variables)
        self.baud = baud
        self._tmp = None
        if log_path is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="pegbot-emu-")
            log_path = Path(self._tmp.name) / "events.log"
        self.log_path = Path(log_path)
        args = [str(fw.harness), str(fw.elf), "--log", str(self.log_path)]
        if not realtime:
            args.append("--free-running")
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline().strip()
        if not line.startswith("PTY "):
            err = self.proc.stderr.read() if self.proc.poll() is not None else ""
            self.stop()
            raise EmulatorError(f"the emulator did not start: {line or err.strip()}")
        self.pty = line.split(" ", 1)[1]

    def events(self, kind: str | None = None) -> list[tuple[int, str, list[str]]]:
        """(t_us, kind, fields) of the event log so far."""
        return read_events(self.log_path, kind)

    def alive(self) -> bool:
        return self.proc.poll() is None

    def stop(self) -> None:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5)
            except subprocess.TimeoutExpired:
                self.proc.kill()
        for f in (self.proc.stdout, self.proc.stderr):
            if f:
                f.close()

    def __enter__(self) -> Emulator:
        return self

    def __exit__(self, *exc) -> None:
        self.stop()
        if self._tmp is not None:
            self._tmp.cleanup()


def read_events(log_path: Path, kind: str | None = None) -> list[tuple[int, str, list[str]]]:
    """(t_us, kind, fields) of a harness event log (emulated microseconds), of one kind or all."""
    out = []
    for raw in Path(log_path).read_text().splitlines():
        parts = raw.split()
        if len(parts) >= 2 and (kind is None or parts[1] == kind):
            out.append((int(parts[0]), parts[1], parts[2:]))
    return out


def wait_for(predicate, timeout_s: float = 2.0, period_s: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period_s)
    return predicate()


__all__ = ["Build", "Emulator", "build", "cache_dir", "make_vars", "read_events", "wait_for"]
