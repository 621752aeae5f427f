"""The host code against the real firmware, running under simavr."""

import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pegbot.robot_io.drivers import BOOT_TIMEOUT_S, Uno
from pegbot.robot_io.emulator import Emulator, make_vars, wait_for
from pegbot.robot_io.exceptions import DeviceRejectedError, DeviceTimeoutError
from pegbot.robot_io.protocol import PROTOCOL_VERSION
from pegbot.robot_io.serial_link import SerialLink

from tests.conftest import run_pegbot

FUZZ_LINES = 10_000
FULL_OFF = 4096  # the event log's count for an output held low (no pulse)
# millis() advances in 1.024 ms ticks and skips one now and then: the watchdog's resolution
MILLIS_QUANTUM_US = 2048


def _toolchain():
    if shutil.which("avr-gcc") is None or not os.path.exists("/usr/include/simavr/sim_avr.h"):
        if os.environ.get("PEGBOT_REQUIRE_EMULATOR"):
            pytest.fail("the AVR toolchain or libsimavr is missing but PEGBOT_REQUIRE_EMULATOR is set")
        pytest.skip("needs gcc-avr, avr-libc, arduino-core-avr, libsimavr-dev, libelf-dev")


@pytest.fixture(scope="module")
def emu():
    _toolchain()
    with Emulator(realtime=True) as e:
        yield e


@pytest.fixture
def uno(emu, params, tmp_path):
    link = SerialLink(emu.pty, timeout_s=0.2, log_path=tmp_path / "lines.jsonl")
    board = Uno(link, params)
    board.connect()  # opening the port reset the board: wait for its sketch
    yield board
    link.close()


def last_servo_counts(emu):
    counts = {}
    for _, _, (ch, c) in emu.events("SERVO"):
        counts[int(ch)] = int(c)
    return counts


def test_handshake_and_status(uno):
    hello = uno.hello()
    assert hello == {"firmware": "pegbot-fw", "protocol": PROTOCOL_VERSION, "compatible": True}
    status = uno.status()
    assert set(status) == {"watchdog_tripped", "last_error", "bad_lines", "good_lines"}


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
    right after reopening a running board's port is lost in the bootloader's wait."""
    link = SerialLink(emu.pty, timeout_s=0.2)
    try:
        assert Uno(link, params).connect()["compatible"]  # the board runs its sketch
    finally:
        link.close()
    resets = len(emu.events("RESET"))
    link = SerialLink(emu.pty, timeout_s=0.2)  # at once: no time for the emulator to look
    try:
        with pytest.raises(DeviceTimeoutError):
            Uno(link, params).hello()
    finally:
        link.close()
    assert len(emu.events("RESET")) > resets


def test_the_link_runs_at_the_firmware_default_rate(uno, emu):
    uno.handshake()
    assert emu.baud == 1_000_000 and uno.link.baud == 1_000_000


def test_a_board_built_for_115200_is_found_by_falling_back(params):
    """pegbot-fw built at 115,200 baud (a board flashed before, or a slow USB bridge): the
    host's first HELLO at 1,000,000 reads garbage, the second rate answers."""
    _toolchain()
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


def test_pulse_widths_reach_the_pca9685(uno, emu, params, rng):
    for _ in range(5):
        q = rng.uniform(params.limits.lower, params.limits.upper)
        for _ in range(40):  # one line a frame, as the host sends them: the slew limit spreads a jump
            frame = uno.set_servos(q)
        assert wait_for(
            lambda f=frame: all(
                last_servo_counts(emu).get(c.channel) == int(f.counts[j])
                for j, c in enumerate(params.calibrations)
            )
        )
        # the counts stand for the asked angles within half a count
        written = np.array([last_servo_counts(emu)[c.channel] for c in params.calibrations])
        half_count = 0.5 * np.abs(uno.codec.decode(written + 1) - uno.codec.decode(written))
        assert np.all(np.abs(uno.codec.decode(written) - q) <= half_count + 1e-12)
    # the prescale was written once at boot: 121 for 50 Hz
    assert ("FE", "79") in [tuple(f) for _, _, f in emu.events("PCA")]


def test_commands_outside_the_joint_limits_are_clamped(uno, params):
    frame = uno.set_servos(params.limits.upper + 1.0)
    one_count = np.abs(uno.codec.decode(frame.counts + 1) - frame.q_commanded)
    # the nearest count inside the servo's pulse range: within one count of the limit, not beyond
    assert np.all(np.abs(frame.q_commanded - params.limits.upper) <= one_count + 1e-12)
    assert params.limits.contains(frame.q_commanded)


def test_motor_duty_and_direction(uno, emu, params):
    for v in (0.1, -0.2, 0.0, 1.0):
        duty, _ = uno.set_speed(v)
        expect_dir = (1, 0) if duty > 0 else (0, 1) if duty < 0 else (0, 0)
        want = [abs(duty), *expect_dir, abs(duty), *expect_dir]
        assert wait_for(lambda w=want: [int(x) for x in emu.events("MOTOR")[-1][2]] == w), (
            v,
            emu.events("MOTOR")[-1],
        )
    assert uno.set_speed(0.01) == (0, 0)  # inside the dead zone
    assert uno.set_speed(5.0)[0] == params.motors.pwm_max  # clamped


@pytest.mark.parametrize(
    "line, reason",
    [
        (b"5 S 100 1500 1500 1500*", "RANGE"),
        (b"6 M 300 0*", "RANGE"),
        (b"7 FLY*", "UNKNOWN"),
        (b"8 S 1500*", "SYNTAX"),
    ],
)
def test_err_replies(uno, line, reason):
    from pegbot.robot_io.protocol import checksum

    body = line[:-1].decode()
    uno.link.send_raw(f"{body}*{checksum(body):02X}\n".encode())
    reply = uno.link.read_line(0.5)
    assert reply.startswith(f"ERR {body.split()[0]} {reason}".encode()), reply


def test_bad_checksum_overlong_and_garbage(uno):
    uno.link.send_raw(b"9 HELLO*00\n")
    assert uno.link.read_line(0.5).startswith(b"ERR 9 CHECKSUM")
    uno.link.send_raw(b"1 " + b"x" * 100 + b"\n")
    assert uno.link.read_line(0.5).startswith(b"ERR ? LONG")
    uno.link.send_raw(bytes([0xFF, 0x00, 0x80]) + b"\n")
    assert uno.link.read_line(0.5).startswith(b"ERR ? SYNTAX")
    with pytest.raises(DeviceRejectedError, match="RANGE"):
        uno.link.command("M", 999, 0)
    assert uno.hello()["compatible"]


@pytest.mark.slow
def test_fuzz_ten_thousand_random_lines(params, rng):
    _toolchain()
    with Emulator(realtime=False) as emu:
        link = SerialLink(emu.pty, timeout_s=0.5)
        uno = Uno(link, params)
        assert uno.connect()["compatible"]
        answered = 0
        for i in range(FUZZ_LINES):
            n = int(rng.integers(1, 90))
            if i % 2:
                body = bytes(rng.integers(32, 127, n).astype(np.uint8))  # printable
            else:
                body = bytes(rng.integers(0, 256, n).astype(np.uint8)).replace(b"\n", b"")
            if not body.replace(b"\r", b""):
                body = b"x"
            link.send_raw(body + b"\n")
            reply = link.read_line(0.5)
            assert reply.startswith(b"ERR"), (body, reply)
            answered += 1
        assert answered == FUZZ_LINES
        assert uno.hello()["compatible"]  # still answers
        status = uno.status()
        assert status["bad_lines"] >= min(FUZZ_LINES, 65535) - 10
        link.close()


def test_watchdog_stops_the_motors_when_the_host_goes_silent(uno, emu, params):
    """robot.toml's motors.watchdog_s after the last valid command, on emulated time."""
    WATCHDOG_S = params.motors.watchdog_s
    uno.set_speed(0.2)
    assert wait_for(lambda: int(emu.events("MOTOR")[-1][2][0]) > 0)
    t_cmd = emu.events("MOTOR")[-1][0]
    time.sleep(0.9)  # silence
    stops = [t for t, _, f in emu.events("MOTOR") if t > t_cmd and int(f[0]) == 0 and int(f[3]) == 0]
    assert stops, "the motors never stopped"
    assert WATCHDOG_S * 1e6 - MILLIS_QUANTUM_US <= stops[0] - t_cmd <= WATCHDOG_S * 1e6 + 50_000
    assert uno.status()["watchdog_tripped"] is True
    # the servos hold: the watchdog writes nothing to the PCA9685
    assert not [t for t, _, _ in emu.events("PCA") if stops[0] - 1000 <= t <= stops[0] + 300_000]


@pytest.mark.slow
def test_device_lost_mid_plan_is_a_clear_error(params, plan_file):
    _toolchain()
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


def test_ping_command(emu):
    r = run_pegbot("ping", "--port", emu.pty, "--json", timeout=60)
    assert r.returncode == 0, r.stderr
    import json

    data = json.loads(r.stdout)
    assert (
        data["firmware"] == "pegbot-fw"
        and data["protocol"] == PROTOCOL_VERSION
        and "watchdog_tripped" in data["status"]
    )
    r = run_pegbot("ping", "--port", "/dev/pegbot-none", timeout=60)
    assert r.returncode == 4 and "ports on this machine" in r.stderr
    r = run_pegbot("ping", "--port", emu.pty, "--serial-log", "/proc/pegbot/lines.jsonl", timeout=60)
    assert r.returncode == 2 and "cannot write the serial log" in r.stderr and "Traceback" not in r.stderr


def test_hardware_station_sends_servo_frames_at_the_frame_rate(emu, params):
    from pegbot.robot_io.station import Station
    from pegbot.robot_io.stations.hardware import HardwareStation

    link = SerialLink(emu.pty, timeout_s=0.2)
    uno = Uno(link, params)
    uno.handshake()
    station = HardwareStation(uno, params, camera=None)
    assert isinstance(station, Station)
    q = params.home_q.copy()
    q[3] += 0.2
    station.command_servos(q)
    n0 = len(emu.events("SERVO"))
    station.wait(0.5)
    frames = (len(emu.events("SERVO")) - n0) / 4
    assert 0.5 * params.pca9685.frame_hz * 0.8 <= frames <= 0.5 * params.pca9685.frame_hz * 1.1
    one_count = np.abs(station.uno.codec.decode(station.uno.last_frame.counts + 1) - station.servo_echo())
    assert np.all(np.abs(station.servo_echo() - q) <= 0.5 * one_count + 1e-12)
    link.close()


@pytest.mark.slow
def test_run_on_the_emulated_board_stops_the_car_when_nothing_is_found(emu, tmp_path):
    import cv2

    cam = tmp_path / "camera"
    cam.mkdir()
    for i in range(60):  # more frames than a 1 s search reads
        cv2.imwrite(str(cam / f"{i:04d}.png"), np.full((480, 640, 3), 180, np.uint8))
    log, lines = tmp_path / "run.jsonl", tmp_path / "lines.jsonl"
    n0 = len(emu.events("MOTOR"))
    r = run_pegbot(
        "run",
        "--port",
        emu.pty,
        "--camera",
        str(cam),
        "--log",
        str(log),
        "--serial-log",
        str(lines),
        "--search-timeout",
        "1.0",
        timeout=120,
    )
    assert r.returncode == 1, r.stderr  # the mission failed: not an error of the command
    assert "target not found" in r.stdout
    motors = emu.events("MOTOR")[n0:]
    assert any(int(f[0]) > 0 and f[1] == "1" for _, _, f in motors)  # it searched, driving ahead
    assert [int(x) for x in motors[-1][2]] == [0, 0, 0, 0, 0, 0]  # and stopped
    import json

    events = [json.loads(x) for x in log.read_text().splitlines()]
    serial = [json.loads(x) for x in lines.read_text().splitlines()]
    assert [e["event"] for e in events[-2:]] == ["mission_end", "parked"]  # the arm left at park
    assert all("dir" not in e for e in events)
    assert {x["dir"] for x in serial} == {"tx", "rx"} and any(" M " in x["line"] for x in serial)
    # one clock: the lines sent during the mission lie between its first and last event
    during = [x["t"] for x in serial if " M " in x["line"]]
    assert events[0]["wall_time"] - 5.0 <= min(during) and max(during) <= events[-1]["wall_time"] + 1.0


def test_the_makefile_defaults_are_the_packaged_robot_toml_figures(params):
    """`make flash` without variables must build what robot.toml describes; another
    robot.toml's figures are what `--make-vars` prints."""
    import re

    makefile = (Path(__file__).resolve().parents[2] / "robot_io" / "firmware" / "Makefile").read_text()
    defaults = {k: int(v) for k, v in re.findall(r"^([A-Z_]+) \?= (\d+)$", makefile, re.M)}
    assert make_vars(params) == defaults
    assert make_vars(params)["PRESCALE"] == 121 and make_vars(params)["SLEW_COUNTS"] == 17
    r = run_pegbot("emulate", "--make-vars", timeout=60)
    assert r.returncode == 0 and r.stdout.split() == [f"{k}={v}" for k, v in defaults.items()], r.stderr
    r = run_pegbot("emulate", "--make-vars", "--params", "/nonexistent/robot.toml", timeout=60)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "robot.toml" in r.stderr


def test_a_robot_at_another_frame_rate_gets_its_own_firmware(params):
    """robot.toml at 60 Hz: the emulated PCA9685 is given that prescale at boot."""
    from dataclasses import replace

    _toolchain()
    fast = replace(params, pca9685=replace(params.pca9685, frame_hz=60.0))
    with Emulator(params=fast) as emu:
        assert wait_for(lambda: any(f[0] == "FE" for _, _, f in emu.events("PCA")), timeout_s=5.0)
        written = [int(f[1], 16) for _, _, f in emu.events("PCA") if f[0] == "FE"]
    assert written[-1] == fast.pca9685.prescale == 101


def test_jog_moves_from_the_park_pose_at_no_more_than_the_speed_limit(emu, params):
    from pegbot.models.servo_codec import ServoCodec

    n0 = len(emu.events("SERVO"))
    r = run_pegbot("jog", "--port", emu.pty, "--joint", "shoulder", "--to", "2.2", "--json")
    assert r.returncode == 0, r.stderr
    codec = ServoCodec.from_params(params)
    j = 1
    channel = params.calibrations[j].channel
    counts = [
        int(c) for _, _, (ch, c) in emu.events("SERVO")[n0:] if int(ch) == channel and int(c) != FULL_OFF
    ]
    assert counts[0] == codec.encode(params.park_q)[j]  # the first frame holds the park pose: no jump
    assert counts[-1] == codec.encode(np.array([0, 2.2, 0, 0]))[j]
    us_per_rad = abs(params.calibrations[j].us_per_rad)
    rad_per_frame = params.velocity_limits()[j] / params.pca9685.frame_hz
    per_frame = rad_per_frame * us_per_rad / (params.pca9685.tick_s * 1e6)  # counts
    assert max(abs(b - a) for a, b in zip(counts, counts[1:], strict=False)) <= per_frame + 1


def test_from_boot_the_outputs_are_off_and_no_pulse_jumps_more_than_the_slew_limit(emu, params):
    """The board starts with every servo output off; the first count a servo gets is written
    as it comes, each later one at most SLEW_COUNTS from the last, however far the host asks."""
    slew = make_vars(params)["SLEW_COUNTS"]
    link = SerialLink(emu.pty, timeout_s=0.2)
    try:
        n0 = len(emu.events("SERVO"))
        uno = Uno(link, params)
        uno.connect()  # opening the port reset the board
        boot = emu.events("SERVO")[n0:]
        assert {int(ch) for _, _, (ch, c) in boot} == {0, 1, 2, 3}
        assert all(int(c) == FULL_OFF for _, _, (ch, c) in boot)
        uno.set_servos(params.park_q)
        far = params.park_q.copy()
        far[2] = params.limits.upper[2]  # the elbow asked to swing ~170 deg at once
        sent = uno.set_servos(far).counts
        for _ in range(60):
            uno.set_servos(far)
        assert wait_for(lambda: last_servo_counts(emu)[params.calibrations[2].channel] == sent[2])
    finally:
        link.close()
    writes = emu.events("SERVO")[n0:]
    for ch in range(4):
        counts = [int(c) for _, _, (k, c) in writes if int(k) == ch and int(c) != FULL_OFF]
        assert counts, ch
        assert max((abs(b - a) for a, b in zip(counts, counts[1:], strict=False)), default=0) <= slew
    first = [
        int(c) for _, _, (k, c) in writes if int(k) == params.calibrations[2].channel and int(c) != FULL_OFF
    ]
    assert first[0] == uno.codec.encode(params.park_q)[2]  # the first count as it came
    assert len(first) >= abs(int(sent[2]) - first[0]) / slew  # the swing took that many lines


def test_park_holds_the_park_pose(emu, params):
    n0 = len(emu.events("SERVO"))
    r = run_pegbot("park", "--port", emu.pty, "--hold", "0.2", "--json")
    assert r.returncode == 0, r.stderr
    from pegbot.models.servo_codec import ServoCodec

    counts = ServoCodec.from_params(params).encode(params.park_q)
    want = {c.channel: int(k) for c, k in zip(params.calibrations, counts, strict=True)}
    last = {}
    for _, _, (ch, c) in emu.events("SERVO")[n0:]:
        last[int(ch)] = int(c)
    assert last == want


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


@pytest.mark.slow
def test_run_stops_the_car_at_once_when_the_camera_gives_no_frame(emu, tmp_path):
    """A camera that stops giving frames while the car searches: a device error (exit 4,
    one line, no traceback), the car stopped by the host at once, the run log complete."""
    import cv2

    cam = tmp_path / "camera"
    cam.mkdir()
    for i in range(3):  # the folder runs out after three frames, as a camera that stops
        cv2.imwrite(str(cam / f"{i:04d}.png"), np.full((480, 640, 3), 180, np.uint8))
    log = tmp_path / "run.jsonl"
    n0 = len(emu.events("MOTOR"))
    r = run_pegbot("run", "--port", emu.pty, "--camera", str(cam), "--log", str(log), "--live", timeout=120)
    assert r.returncode == 4, r.stderr
    ours = [x for x in r.stderr.strip().splitlines() if not x.startswith("INFO:drake:")]
    live, error = ours  # the live view's address, then the error
    assert live.startswith("pegbot run: live view at http") and "Traceback" not in r.stderr
    assert "no camera frame" in error and "car stopped" in error
    motors = emu.events("MOTOR")[n0:]
    assert any(int(f[0]) > 0 for _, _, f in motors)  # it was driving
    assert [int(x) for x in motors[-1][2]] == [0, 0, 0, 0, 0, 0]
    import json

    events = [json.loads(x)["event"] for x in log.read_text().splitlines()]
    assert events[-2:] == ["device_error", "stopped"]
