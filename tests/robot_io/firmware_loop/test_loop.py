"""Firmware in the loop, board level: the real firmware under the harness in lockstep mode
(emulated time advances only when the caller says), its reset and boot, the AVR watchdog
after a hang, and the fault grammar."""

import numpy as np
import pytest

from pegbot.robot_io.firmware_loop.loop import PCA_OFF, EmulatedBoard, Fault
from pegbot.robot_io.hardware.protocol import encode, parse_reply
from tests.conftest import require_toolchain

BAUD = 1_000_000
BOOT_S = 1.0
STEP_S = 1e-3
AVR_WDT_S = 0.25  # the firmware's WDTO_250MS (the AVR's own oscillator: +-10 % on a real chip)


@pytest.fixture
def board(params):
    require_toolchain()
    b = EmulatedBoard(params=params, boot_delay_s=BOOT_S)
    yield b
    b.close()


def exchange(board, t, line: bytes, wait_s=5e-3):
    """Send `line` at emulated time t (s), run `wait_s`; (t after, the bytes received)."""
    if board.state.t_s < t:
        board.run_to(t)
    got = board.run_to(t + STEP_S, line).sent
    t += STEP_S
    end = t + wait_s
    while t < end and b"\n" not in got:
        t += STEP_S
        got += board.run_to(t).sent
    return t, got


def greet(board, t0=BOOT_S + 0.2):
    board.open(BAUD)
    board.run_to(t0)
    t, got = exchange(board, t0, encode(1, "HELLO"))
    assert parse_reply(got).ok, got
    return t


def test_the_board_boots_after_the_bootloaders_wait_on_the_callers_clock(board):
    st = board.open(BAUD)
    assert st.resets == 1 and st.channel_counts == (PCA_OFF,) * 4
    # within the bootloader's wait the HELLO is lost; the clock does not move by itself
    t, got = exchange(board, 0.5, encode(1, "HELLO"), wait_s=0.1)
    assert got == b"" and board.state.t_s == pytest.approx(t, abs=1e-6)
    t, got = exchange(board, BOOT_S + 0.2, encode(2, "HELLO"))
    reply = parse_reply(got)
    assert reply.ok and reply.seq == 2 and reply.payload.startswith("pegbot-fw")


def test_firmware_loop_runs_are_deterministic(params):
    """Two boards fed the same bytes at the same emulated times answer and drive alike."""
    require_toolchain()
    runs = []
    for _ in range(2):
        b = EmulatedBoard(params=params, boot_delay_s=BOOT_S)
        try:
            t = greet(b)
            trace = []
            for k in range(20):
                t, got = exchange(b, t, encode(10 + k, "S", 300 + k, 310, 320, 330 - k))
                trace.append((round(t, 6), got, b.state.channel_counts))
            t, got = exchange(b, t, encode(40, "M", 120, -120))
            trace.append((round(t, 6), got, b.state.motor_pins))
            runs.append(trace)
        finally:
            b.close()
    assert runs[0] == runs[1]


def test_servo_and_motor_lines_reach_the_pca9685_and_the_l298n(board):
    t = greet(board)
    t, got = exchange(board, t, encode(2, "S", 300, 310, 320, 330))
    assert parse_reply(got).ok
    t += 2e-3  # the I2C writes follow the ACK
    st = board.run_to(t)
    assert st.channel_counts == (300, 310, 320, 330)
    t, got = exchange(board, t, encode(3, "M", 100, -100))
    st = board.run_to(t + 1e-3)
    assert st.track_duties() == (100, -100)


def test_a_hung_sketch_is_reset_by_the_avr_watchdog_which_stops_the_motors(board):
    """A sketch that hangs with the motors driven (timer 0's PWM runs on without the CPU)
    is restarted by the AVR's own watchdog: the pins fall back, the drive is cut, the board
    comes back refusing servo and motor lines until greeted."""
    t = greet(board)
    t, _ = exchange(board, t, encode(2, "M", 150, 150))
    st = board.run_to(t + 1e-3)
    assert st.track_duties() == (150, 150)
    t += 1e-3
    board.fault("hang")
    t_hang, resets = t, st.resets
    while board.state.resets == resets and t < t_hang + 1.0:
        t += STEP_S
        board.run_to(t)
    assert board.state.resets == resets + 1
    assert AVR_WDT_S * 0.9 <= t - t_hang <= AVR_WDT_S * 1.3
    assert board.state.track_duties() == (0, 0)
    t, got = exchange(board, t + 0.05, encode(3, "M", 150, 150))
    assert parse_reply(got).payload == "RESET"
    assert board.state.channel_counts == (PCA_OFF,) * 4  # the sketch's start: outputs off
    assert [e[2] for e in board.events("RESET")][-1] == ["watchdog"]


def test_a_brown_out_restarts_the_sketch_without_the_bootloaders_wait(board):
    t = greet(board)
    board.fault("reset")
    t, got = exchange(board, t + 0.05, encode(2, "S", 300, 310, 320, 330))
    assert parse_reply(got).payload == "RESET"  # booted within 50 ms: no bootloader wait
    assert board.state.resets == 2


def test_the_motors_watchdog_cuts_the_drive_on_emulated_time(board, params):
    t = greet(board)
    t, _ = exchange(board, t, encode(2, "M", 150, 150))
    t_cmd = t
    while any(board.state.track_duties()) or t == t_cmd:
        t += STEP_S
        board.run_to(t)
        assert t < t_cmd + 1.0, "the drive was never cut"
    assert params.motors.watchdog_s - 0.005 <= t - t_cmd <= params.motors.watchdog_s + 0.01


@pytest.mark.parametrize(
    ("text", "fault"),
    [
        ("unplug@3.5", Fault("unplug", 3.5)),
        ("reset@0", Fault("reset", 0.0)),
        ("stall@12", Fault("stall", 12.0)),
        ("noise:0.001@2", Fault("noise", 2.0, 0.001)),
        ("camera-timeout@1.5", Fault("camera-timeout", 1.5)),
        ("camera-lost@4", Fault("camera-lost", 4.0)),
    ],
)
def test_faults_parse(text, fault):
    assert Fault.parse(text) == fault
    assert Fault.parse(str(fault)) == fault


@pytest.mark.parametrize(
    "text", ["unplug", "unplug@", "unplug@-1", "melt@2", "noise@2", "noise:2@1", "reset:0.1@2", "reset@nan"]
)
def test_bad_faults_say_what_is_expected(text):
    with pytest.raises(ValueError, match="fault"):
        Fault.parse(text)


def test_track_duties_follow_the_l298n_truth_table():
    from pegbot.robot_io.firmware_loop.loop import BoardState

    def duties(pins):
        return BoardState(0.0, (PCA_OFF,) * 4, pins, 0, b"").track_duties()

    assert duties((200, 1, 0, 90, 0, 1)) == (200, -90)
    assert duties((200, 1, 1, 90, 0, 0)) == (0, 0)  # brake, coast
    assert np.all(np.array(duties((0, 1, 0, 0, 1, 0))) == 0)
