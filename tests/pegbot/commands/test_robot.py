"""`pegbot ping`, `jog`, `park` and `run` against pegbot-fw under simavr."""

import numpy as np
import pytest

from pegbot.robot_io.hardware.protocol import PROTOCOL_VERSION
from tests.conftest import run_pegbot

FUZZ_LINES = 10_000
FULL_OFF = 4096  # the event log's count for an output held low (no pulse)
# millis() advances in 1.024 ms ticks and skips one now and then: the watchdog's resolution
MILLIS_QUANTUM_US = 2048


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
