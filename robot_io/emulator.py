"""Build the firmware and run it under the simavr harness, for users without a board and
for the tests: `with Emulator() as emu: SerialLink(emu.pty)`."""

from __future__ import annotations

import shutil
import subprocess
import tempfile
import time
from pathlib import Path

from robot_io.exceptions import EmulatorError

FIRMWARE_DIR = Path(__file__).resolve().parent / "firmware"
ELF = FIRMWARE_DIR / "build" / "pegbot_fw.elf"
HARNESS = FIRMWARE_DIR / "emulator" / "build" / "harness"
NEEDS = "gcc-avr avr-libc arduino-core-avr libsimavr-dev libelf-dev pkg-config"


def build(quiet: bool = True) -> None:
    """`make` the firmware and the harness (both incremental)."""
    if shutil.which("avr-gcc") is None:
        raise EmulatorError(f"avr-gcc not found: apt-get install {NEEDS}")
    for target in ("all", "emulator"):
        r = subprocess.run(["make", "-C", str(FIRMWARE_DIR), target], capture_output=True, text=True)
        if r.returncode != 0:
            tail = (r.stderr or r.stdout).strip().splitlines()[-3:]
            raise EmulatorError(f"building the firmware ({target}) failed: {' | '.join(tail)}; needs {NEEDS}")


class Emulator:
    """The firmware running under simavr: `pty` is the serial port, `log_path` the event log."""

    def __init__(
        self, *, realtime: bool = True, log_path: Path | str | None = None, build_first: bool = True
    ):
        if build_first:
            build()
        self._tmp = None
        if log_path is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="pegbot-emu-")
            log_path = Path(self._tmp.name) / "events.log"
        self.log_path = Path(log_path)
        args = [str(HARNESS), str(ELF), "--log", str(self.log_path)]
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
        out = []
        for raw in self.log_path.read_text().splitlines():
            parts = raw.split()
            if len(parts) >= 2 and (kind is None or parts[1] == kind):
                out.append((int(parts[0]), parts[1], parts[2:]))
        return out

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


def wait_for(predicate, timeout_s: float = 2.0, period_s: float = 0.01) -> bool:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if predicate():
            return True
        time.sleep(period_s)
    return predicate()


__all__ = ["ELF", "HARNESS", "Emulator", "build", "wait_for"]
