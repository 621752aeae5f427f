"""pegbot-fw's own behaviour under simavr: replies, PCA9685 pulses, clamps, motors, the
watchdog, boot, park, its build."""

import time
from pathlib import Path

import numpy as np
import pytest

from pegbot.models.servo_codec import ServoCodec
from pegbot.robot_io.exceptions import DeviceRejectedError
from pegbot.robot_io.firmware_loop.emulator import Emulator, make_vars, wait_for
from pegbot.robot_io.hardware.drivers import Uno
from pegbot.robot_io.hardware.protocol import PROTOCOL_VERSION
from pegbot.robot_io.hardware.serial_link import SerialLink
from tests.conftest import last_servo_counts, require_toolchain, run_pegbot

FUZZ_LINES = 10_000
FULL_OFF = 4096  # the event log's count for an output held low (no pulse)
# millis() advances in 1.024 ms ticks and skips one now and then: the watchdog's resolution
MILLIS_QUANTUM_US = 2048


def test_handshake_and_status(uno):
    hello = uno.hello()
    assert hello == {"firmware": "pegbot-fw", "protocol": PROTOCOL_VERSION, "compatible": True}
    status = uno.status()
    assert set(status) == {"watchdog_tripped", "last_error", "bad_lines", "good_lines"}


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
    from pegbot.robot_io.hardware.protocol import checksum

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
    require_toolchain()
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


def test_the_makefile_defaults_are_the_packaged_robot_toml_figures(params):
    """`make flash` without variables must build what robot.toml describes; another
    robot.toml's figures are what `--make-vars` prints."""
    import re

    makefile = (
        Path(__file__).resolve().parents[3] / "robot_io" / "hardware" / "firmware" / "Makefile"
    ).read_text()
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

    require_toolchain()
    fast = replace(params, pca9685=replace(params.pca9685, frame_hz=60.0))
    with Emulator(params=fast) as emu:
        assert wait_for(lambda: any(f[0] == "FE" for _, _, f in emu.events("PCA")), timeout_s=5.0)
        written = [int(f[1], 16) for _, _, f in emu.events("PCA") if f[0] == "FE"]
    assert written[-1] == fast.pca9685.prescale == 101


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


def park_counts(params) -> dict[int, int]:
    """The park pose's PCA9685 count on each servo's channel."""
    counts = ServoCodec.from_params(params).encode(params.park_q)
    return {c.channel: int(k) for c, k in zip(params.calibrations, counts, strict=True)}


def test_park_holds_the_park_pose(emu, params):
    n0 = len(emu.events("SERVO"))
    r = run_pegbot("park", "--port", emu.pty, "--hold", "0.2", "--json")
    assert r.returncode == 0, r.stderr
    want = park_counts(params)
    last = {}
    for _, _, (ch, c) in emu.events("SERVO")[n0:]:
        last[int(ch)] = int(c)
    assert last == want


def test_a_frames_four_counts_reach_the_outputs_together(emu, params):
    """One I2C transaction writes all four channels and the PCA9685 changes its outputs at
    its STOP: every frame's four counts take effect at one instant, so no PWM period carries
    half a frame (a shoulder's step without the elbow's). The writes are grouped by their
    instant (the log may be read while a STOP's lines are still being written)."""
    link = SerialLink(emu.pty, timeout_s=0.2)

    def instants():
        groups: dict[int, dict[int, int]] = {}
        for t, _, (ch, c) in emu.events("SERVO"):
            groups.setdefault(t, {})[int(ch)] = int(c)
        return [groups[t] for t in sorted(groups)]

    def after_park(park):
        """The instants after the park's last one (the boot's writes, or a park logged
        late, are before it; the frames are sent after the park, so they follow it)."""
        groups = instants()
        last = max((i for i, g in enumerate(groups) if g == park), default=None)
        return [] if last is None else groups[last + 1 :]

    try:
        uno = Uno(link, params)
        uno.connect()
        park = park_counts(params)
        uno.set_servos(params.park_q)
        assert wait_for(lambda: park in instants())
        q = params.park_q.copy()
        for k in range(1, 6):  # every joint a few counts on, each frame
            q = q + 0.02 * k * np.array([1.0, -1.0, 1.0, -1.0])
            uno.set_servos(q)
        assert wait_for(lambda: len(after_park(park)) >= 5 and len(after_park(park)[4]) == 4)
    finally:
        link.close()
    frames = after_park(park)
    assert len(frames) == 5
    assert all(set(frame) == {0, 1, 2, 3} for frame in frames)  # the four at one instant each
