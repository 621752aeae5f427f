"""`pegbot ping`, `jog`, `park` and `run` against pegbot-fw under simavr."""

import os

import numpy as np
import pytest

from pegbot.robot_io.hardware.protocol import PROTOCOL_VERSION
from tests.conftest import last_servo_counts, run_pegbot

FUZZ_LINES = 10_000
FULL_OFF = 4096  # the event log's count for an output held low (no pulse)
# millis() advances in 1.024 ms ticks and skips one now and then: the watchdog's resolution
MILLIS_QUANTUM_US = 2048
HELD_S = 0.05  # a motor state that lasts this long is a step of `pegbot drive`, not a transition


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


def test_jog_moves_from_the_park_pose_at_no_more_than_the_speed_limit(emu, params, tmp_path):
    from pegbot.models.servo_codec import ServoCodec

    n0 = len(emu.events("SERVO"))
    fresh = {"XDG_STATE_HOME": str(tmp_path / "state")}  # pegbot has left no arm on this port
    r = run_pegbot("jog", "--port", emu.pty, "--joint", "shoulder", "--to", "2.2", "--json", env=fresh)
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

    # the next one-shot jog (the port opened again: the board reset) starts where this one
    # left the arm, not at park
    n1 = len(emu.events("SERVO"))
    r = run_pegbot("jog", "--port", emu.pty, "--joint", "elbow", "--to", "-2.5", "--json", env=fresh)
    assert r.returncode == 0, r.stderr
    frames = {}
    for _, _, (ch, c) in emu.events("SERVO")[n1:]:
        if int(c) != FULL_OFF:
            frames.setdefault(int(ch), []).append(int(c))
    assert frames[channel][0] == codec.encode(np.array([0, 2.2, 0, 0]))[j]  # the shoulder stays
    assert set(frames[channel]) == {codec.encode(np.array([0, 2.2, 0, 0]))[j]}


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


@pytest.mark.slow
def test_an_interrupted_run_closes_its_station_and_the_next_jog_starts_where_it_left_the_arm(
    emu, params, tmp_path
):
    """SIGTERM during the search: exit 143, one line, the car stopped and the arm held; the
    handle closed, so the next one-shot jog's first frame is the run's last pose (not park)."""
    import signal
    import subprocess
    import sys
    import time

    import cv2

    from pegbot.models.servo_codec import ServoCodec

    cam = tmp_path / "camera"
    cam.mkdir()
    for i in range(400):
        cv2.imwrite(str(cam / f"{i:04d}.png"), np.full((480, 640, 3), 180, np.uint8))
    state = {"XDG_STATE_HOME": str(tmp_path / "state")}
    n0 = len(emu.events("MOTOR"))
    p = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "pegbot",
            "run",
            "--port",
            emu.pty,
            "--camera",
            str(cam),
            "--search-timeout",
            "60",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=os.environ | state,
    )
    deadline = time.monotonic() + 90
    while not any(int(f[0]) > 0 for _, _, f in emu.events("MOTOR")[n0:]):  # searching: driving
        assert p.poll() is None and time.monotonic() < deadline, p.communicate()
        time.sleep(0.2)
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    ours = [x for x in err.strip().splitlines() if not x.startswith("INFO:drake:")]
    assert p.returncode == 143 and "Traceback" not in err, err
    assert ours[-1].startswith("pegbot run: interrupted (SIGTERM)") and "servos holding" in ours[-1]
    assert [int(x) for x in emu.events("MOTOR")[-1][2]] == [0, 0, 0, 0, 0, 0]
    held = last_servo_counts(emu)
    codec = ServoCodec.from_params(params)
    assert [held[c.channel] for c in params.calibrations] != list(codec.encode(params.park_q))
    n1 = len(emu.events("SERVO"))
    r = run_pegbot("jog", "--port", emu.pty, "--joint", "elbow", "--to", "-2.5", env=state)
    assert r.returncode == 0, r.stderr
    first: dict[int, int] = {}
    for _, _, (ch, c) in emu.events("SERVO")[n1:]:
        if int(c) != FULL_OFF:
            first.setdefault(int(ch), int(c))
    yaw = params.calibrations[0].channel
    assert first[yaw] == held[yaw]  # the joint not jogged starts (and stays) where the run left it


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
    calibration, live, error = ours  # the calibration in force, the live view's address, the error
    assert calibration.startswith("pegbot run: calibration: none (")
    assert live.startswith("pegbot run: live view at http") and "Traceback" not in r.stderr
    assert "no camera frame" in error and "car stopped" in error
    motors = emu.events("MOTOR")[n0:]
    assert any(int(f[0]) > 0 for _, _, f in motors)  # it was driving
    assert [int(x) for x in motors[-1][2]] == [0, 0, 0, 0, 0, 0]
    import json

    events = [json.loads(x)["event"] for x in log.read_text().splitlines()]
    assert events[-2:] == ["device_error", "stopped"]


def test_drive_turns_each_track_alone_then_both_and_stops(emu, params):
    """The L298N's pins as the emulator logs them: the left track alone, the right alone,
    both ahead, both back, each at the low duty, and the motors off at the end."""
    n0 = len(emu.events("MOTOR"))
    r = run_pegbot("drive", "--port", emu.pty, "--seconds", "0.2", "--pause", "0.1", "--json", timeout=60)
    assert r.returncode == 0, r.stderr
    import json

    duty = params.motors.pwm_dead_zone + 20
    steps = [(s["left_pwm"], s["right_pwm"]) for s in json.loads(r.stdout)["steps"]]
    assert steps == [(duty, 0), (0, duty), (duty, duty), (-duty, -duty)]
    events = emu.events("MOTOR")[n0:]
    held = []  # the pins' states that lasted (the firmware sets one motor, then the other)
    for (t, _, f), (t_next, _, _) in zip(events, events[1:], strict=False):
        state = (int(f[0]), int(f[1]), int(f[3]), int(f[4]))  # ENA, IN1, ENB, IN3
        if (int(t_next) - int(t)) * 1e-6 >= HELD_S and state[0::2] != (0, 0):
            if not held or held[-1] != state:
                held.append(state)
    duties = [(a, b) for a, _, b, _ in held]
    assert duties == [(duty, 0), (0, duty), (duty, duty), (duty, duty)], held
    # ahead and back: each enabled track's direction pin flips between the last two steps
    assert held[2][1] != held[3][1] and held[2][3] != held[3][3]
    assert [int(x) for x in emu.events("MOTOR")[-1][2]] == [0, 0, 0, 0, 0, 0]
    for bad in (("--duty", "10"), ("--duty", "999"), ("--seconds", "30")):
        r = run_pegbot("drive", "--port", emu.pty, *bad, timeout=60)
        assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1, r.stderr


def test_flash_builds_for_the_robot_toml_and_names_avrdude(tmp_path):
    """--dry-run: the image built with robot.toml's figures, the avrdude command as a list
    (no shell); without avrdude on PATH, one line that says how to install it."""
    import json
    import shutil

    from pegbot.robot_io.firmware_loop.emulator import make_vars
    from tests.conftest import require_toolchain

    require_toolchain()
    r = run_pegbot("flash", "--port", "/dev/ttyACM0", "--dry-run", "--json", timeout=300)
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["make_vars"] == make_vars()
    assert data["command"][:3] == ["avrdude", "-p", "atmega328p"] and "/dev/ttyACM0" in data["command"]
    assert data["command"][-1] == f"flash:w:{data['hex']}:i" and os.path.getsize(data["hex"]) > 1000
    no_avrdude = {"PATH": str(tmp_path)}  # nothing on it
    r = run_pegbot("flash", "--port", "/dev/ttyACM0", timeout=300, env=no_avrdude)
    assert r.returncode == 2 and "apt-get install avrdude" in r.stderr
    if shutil.which("avrdude") is not None:  # a port that is no Uno: why avrdude failed, not its sign-off
        r = run_pegbot("flash", "--port", "/dev/null", timeout=300)
        assert r.returncode == 4 and "Thank you" not in r.stderr and "/dev/null" in r.stderr, r.stderr
        assert r.stderr.count("\n") == 1
