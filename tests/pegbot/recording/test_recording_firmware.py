"""Recordings through the robot's own code path: `sim --firmware --record` keeps every
serial line, and `run --camera RUN.mcap` drives the mission on the emulated board from a
recording's frames, recording again."""

import json

import numpy as np
import pytest

from pegbot.models.scenario import scenario_to_toml
from tests.conftest import require_toolchain, run_pegbot
from tests.pegbot.mission.test_mission import documented_scenarios
from tests.pegbot.recording.test_recording import read_all


@pytest.fixture(scope="module")
def firmware_run(tmp_path_factory):
    require_toolchain()
    d = tmp_path_factory.mktemp("fw")
    # a held-out placement: the built-in one grazes the board under the firmware's timing (issue 29)
    scenario = d / "scenario.toml"
    scenario.write_text(scenario_to_toml(next(iter(documented_scenarios(1, 2026)))))
    r = run_pegbot(
        "sim",
        "--firmware",
        "--scenario",
        scenario,
        "--record",
        d / "run.mcap",
        "--serial-log",
        d / "lines.jsonl",
        "--json",
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    return d


@pytest.mark.slow
def test_firmware_run_records_every_serial_line(firmware_run):
    d = firmware_run
    types, msgs = read_all(d / "run.mcap")
    assert types["/pegbot/serial"] == "std_msgs/msg/String"
    recorded = [json.loads(m.data) for _, m in msgs["/pegbot/serial"]]
    assert recorded == [json.loads(x) for x in (d / "lines.jsonl").read_text().splitlines()]
    assert {x["dir"] for x in recorded} == {"tx", "rx"}
    r = run_pegbot("log", d / "run.mcap", "--serial")
    assert [json.loads(x) for x in r.stdout.splitlines()] == recorded
    r = run_pegbot("replay", d / "run.mcap", "--json", "--calibration", "none")
    assert r.returncode == 0 and json.loads(r.stdout)["same"] is True, r.stdout + r.stderr


@pytest.mark.slow
def test_run_drives_the_mission_from_a_recording(firmware_run, emu, tmp_path):
    d = firmware_run
    r = run_pegbot(
        "run", "--port", emu.pty, "--camera", d / "run.mcap", "--record", tmp_path / "again.mcap", timeout=300
    )
    assert r.returncode in (0, 1), r.stderr  # the mission ends either way: its frames are not its motion
    assert "Traceback" not in r.stderr and "frames to" in r.stderr
    _, source = read_all(d / "run.mcap")
    _, again = read_all(tmp_path / "again.mcap")
    frames = again["/camera/color/image_raw"]
    assert 0 < len(frames) <= len(source["/camera/color/image_raw"])
    for (_, a), (_, b) in zip(frames, source["/camera/color/image_raw"], strict=False):
        assert np.array_equal(np.asarray(a.data), np.asarray(b.data))  # the recording's frames, in order
    lines = again["/pegbot/serial"]
    assert any(" M " in json.loads(m.data)["line"] for _, m in lines)  # the car was driven
    assert len(again["/pegbot/events"]) > 0 and len(again["/joint_commands"]) > 0
