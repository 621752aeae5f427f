"""The serial link to pegbot-fw under simavr: the reset on opening the port, the rate and
its fallback, a board lost or restarted under the host."""

import os
import subprocess
import sys
import time

import pytest

from pegbot.robot_io.exceptions import DeviceTimeoutError
from pegbot.robot_io.firmware_loop.emulator import Emulator, wait_for
from pegbot.robot_io.hardware.drivers import BOOT_TIMEOUT_S, Uno
from pegbot.robot_io.hardware.serial_link import SerialLink
from tests.conftest import require_toolchain

FUZZ_LINES = 10_000
FULL_OFF = 4096  # the event log's count for an output held low (no pulse)
# millis() advances in 1.024 ms ticks and skips one now and then: the watchdog's resolution
MILLIS_QUANTUM_US = 2048
REOPEN_TRIES = 3


def test_opening_the_port_resets_the_board_and_the_host_waits_for_its_boot(emu, params):
    """As the Uno's DTR line does: the sketch starts again after the bootloader's second;
    a HELLO sent at once is lost, `connect` keeps saying it until the board answers."""
    resets = len(emu.events("RESET"))
    link = SerialLink(emu.pty, timeout_s=0.2)
    try:
        board = Uno(link, params)
        with pytest.raises(DeviceTimeoutError):
            board.hello()  # three attempts within 0.6 s: the bootloader still holds the sketch
        t = time.monotonic()
        assert board.connect()["compatible"]
        assert time.monotonic() - t < BOOT_TIMEOUT_S
    finally:
        link.close()
    assert len(emu.events("RESET")) == resets + 1


def test_a_port_closed_and_opened_again_at_once_resets_the_board_again(emu, params):
    """A real Uno resets on every open (DTR), however soon after the last close: a HELLO
    right after reopening a running board's port is lost in the bootloader's wait. The
    emulator sees an open through inotify before it reads what follows it; where it has
    only POLLHUP to go by it may notice one late and the running sketch answers, so the
    reopening is tried up to REOPEN_TRIES times."""
    lost = False
    for _ in range(REOPEN_TRIES):
        link = SerialLink(emu.pty, timeout_s=0.2)
        try:
            assert Uno(link, params).connect()["compatible"]  # the board runs its sketch
        finally:
            link.close()
        resets = len(emu.events("RESET"))
        link = SerialLink(emu.pty, timeout_s=0.2)  # at once: no time for the emulator to look
        try:
            Uno(link, params).hello()
        except DeviceTimeoutError:
            lost = True
        finally:
            link.close()
        assert wait_for(lambda n=resets: len(emu.events("RESET")) > n)  # noticed, if late
        if lost:
            break
    assert lost, "every HELLO right after reopening the port was answered: the board never reset in time"


def test_the_link_runs_at_the_firmware_default_rate(uno, emu):
    uno.handshake()
    assert emu.baud == 1_000_000 and uno.link.baud == 1_000_000


def test_a_board_built_for_115200_is_found_by_falling_back(params):
    """pegbot-fw built at 115,200 baud (a board flashed before, or a slow USB bridge): the
    host's first HELLO at 1,000,000 reads garbage, the second rate answers."""
    require_toolchain()
    with Emulator(baud=115_200) as slow:
        link = SerialLink(slow.pty, timeout_s=0.2)
        try:
            hello = Uno(link, params).handshake()
            assert hello["compatible"] and link.baud == 115_200
        finally:
            link.close()


def test_a_host_at_the_wrong_rate_gets_no_reply_that_says_so(emu, params):
    link = SerialLink(emu.pty, timeout_s=0.1, bauds=(115_200,))
    try:
        with pytest.raises(DeviceTimeoutError, match="at 115200 baud"):
            Uno(link, params).handshake()
    finally:
        link.close()


@pytest.mark.slow
def test_device_lost_mid_plan_is_a_clear_error(params, plan_file):
    require_toolchain()
    plan = plan_file  # written by `pegbot plan --out`, which must exit 0
    emu = Emulator(realtime=True)
    n0 = len(emu.events("SERVO"))
    proc = subprocess.Popen(
        [sys.executable, "-m", "pegbot", "execute", str(plan), "--port", emu.pty],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert wait_for(lambda: len(emu.events("SERVO")) > n0 + 4 * 20, timeout_s=120)  # 20 frames played
    emu.stop()
    out, err = proc.communicate(timeout=60)
    assert proc.returncode == 4, (out, err)
    assert "lost the device" in err or "no reply" in err
    assert "Traceback" not in err and len(err.strip().splitlines()) == 1


def test_a_board_that_restarts_under_the_host_refuses_to_be_driven_blind(emu, params):
    """A second open of the port resets the board as DTR does (a brown-out does the same):
    once its sketch is back, servo and motor lines get ERR RESET until a HELLO."""
    from pegbot.robot_io.exceptions import DeviceResetError

    link = SerialLink(emu.pty, timeout_s=0.2)
    try:
        uno = Uno(link, params)
        uno.connect()
        uno.set_servos(params.park_q)
        resets = len(emu.events("RESET"))
        os.close(os.open(emu.pty, os.O_RDWR | os.O_NOCTTY))  # the board resets under the host
        assert wait_for(lambda: len(emu.events("RESET")) > resets)
        time.sleep(1.3)  # the bootloader's wait
        with pytest.raises(DeviceResetError) as e:
            uno.set_servos(params.home_q)
        assert "restarted" in str(e.value)
        with pytest.raises(DeviceResetError):
            uno.set_speed(0.1)
        assert uno.connect()["compatible"]  # greeted again: it may be driven
        uno.set_servos(params.park_q)
    finally:
        link.close()


def test_a_line_the_port_took_is_not_a_lost_device_when_the_host_stalls(monkeypatch):
    """pyserial checks its write deadline after the write returns: a host thread holding the
    GIL past the reply timeout (the recorder compressing a frame: a CI failure) made a line
    the port had taken count as a lost device."""
    import serial.serialposix

    stall_s = 0.06
    real_write = os.write

    def write_then_stall(fd, data):
        n = real_write(fd, data)
        time.sleep(stall_s)
        return n

    master, slave = os.openpty()
    link = SerialLink(os.ttyname(slave), timeout_s=stall_s / 3)
    monkeypatch.setattr(serial.serialposix.os, "write", write_then_stall)
    try:
        for i in range(3):
            link._write(f"{i} M 0 0\n".encode())
    finally:
        monkeypatch.undo()
        link.close()
    assert os.read(master, 4096).count(b"M 0 0") == 3
    os.close(master)
    os.close(slave)
