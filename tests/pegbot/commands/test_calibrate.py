"""`pegbot calibrate`: the arm's calibration on the simulated robot against the scenario's
truth, the file it writes in force for the other commands, the printables, bad input."""

import json

import numpy as np
import pytest

from tests.conftest import run_pegbot

# a realistic robot (the default flaws) with offsets near a spline tooth's half and a
# camera bracket millimetres and degrees off
TRUTH = {
    "joint_offsets": [-0.0599, -0.0507, 0.0790, -0.1026],
    "camera_offset": [0.0010, 0.0023, -0.0031],
    "camera_rotation": [-0.0466, -0.0236, 0.0165],
}
YAW_TOL_RAD = np.radians(0.5)
PITCH_TOL_RAD = np.radians(0.3)
CAMERA_TOL_M = 1e-3
CAMERA_TOL_RAD = np.radians(0.3)


@pytest.mark.slow
def test_calibrate_arm_in_simulation_recovers_the_scenario_and_its_file_is_in_force(tmp_path):
    scenario = tmp_path / "robot.toml"
    scenario.write_text("[calibration_error]\n" + "".join(f"{k} = {v}\n" for k, v in TRUTH.items()))
    out = tmp_path / "calibration.toml"
    r = run_pegbot("calibrate", "arm", "--sim", "--scenario", scenario, "--out", out, "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["out"] == str(out) and out.is_file()
    assert data["views"] >= 8 and data["residual_px"] < 1.0 and data["held"] == {}
    err = np.abs(np.array(data["joint_offsets_rad"]) - TRUTH["joint_offsets"])
    assert err[0] < YAW_TOL_RAD and np.all(err[1:] < PITCH_TOL_RAD), np.degrees(err)
    assert np.all(np.abs(np.array(data["camera_offset_m"]) - TRUTH["camera_offset"]) < CAMERA_TOL_M)
    assert np.all(np.abs(np.array(data["camera_rotation_rad"]) - TRUTH["camera_rotation"]) < CAMERA_TOL_RAD)
    assert set(data["std"]) >= {"joint_offsets_rad", "camera_offset_m", "camera_rotation_rad"}

    m = run_pegbot("model", "--calibration", out, "--json")
    assert m.returncode == 0, m.stderr
    assert json.loads(m.stdout)["calibration"] == str(out)
    assert json.loads(m.stdout)["calibration_summary"]["views"] == data["views"]


@pytest.mark.slow
def test_calibrate_arm_through_the_firmware_in_the_loop_recovers_the_scenario(tmp_path):
    """The hardware path (serial link, driver, hardware station, pegbot-fw under simavr)."""
    from tests.conftest import require_toolchain

    require_toolchain()
    scenario = tmp_path / "robot.toml"
    scenario.write_text("[calibration_error]\n" + "".join(f"{k} = {v}\n" for k, v in TRUTH.items()))
    out, serial = tmp_path / "calibration.toml", tmp_path / "serial.jsonl"
    r = run_pegbot(
        "calibrate", "arm", "--sim", "--firmware", "--scenario", scenario, "--out", out,
        "--serial-log", serial, "--json",
    )  # fmt: skip
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert out.is_file() and data["held"] == {}
    err = np.abs(np.array(data["joint_offsets_rad"]) - TRUTH["joint_offsets"])
    assert err[0] < YAW_TOL_RAD and np.all(err[1:] < PITCH_TOL_RAD), np.degrees(err)
    assert np.all(np.abs(np.array(data["camera_offset_m"]) - TRUTH["camera_offset"]) < CAMERA_TOL_M)
    assert np.all(np.abs(np.array(data["camera_rotation_rad"]) - TRUTH["camera_rotation"]) < CAMERA_TOL_RAD)
    lines = [json.loads(x) for x in serial.read_text().splitlines()]
    drive = [x["line"].split("*")[0].split()[2:] for x in lines if x["dir"] == "tx" and " M " in x["line"]]
    assert any(d != ["0", "0"] for d in drive)  # the car driven between its two stops
    assert drive[-1] == ["0", "0"]  # ... and left stopped


def test_calibrate_arm_firmware_needs_sim_and_a_serial_log_needs_a_wire(tmp_path):
    r = run_pegbot("calibrate", "arm", "--firmware", "--port", "/dev/null")
    assert r.returncode == 2 and "--sim" in r.stderr
    r = run_pegbot("calibrate", "arm", "--sim", "--serial-log", tmp_path / "lines.jsonl")
    assert r.returncode == 2 and "--serial-log" in r.stderr and "Traceback" not in r.stderr


def test_model_says_no_calibration_is_in_force_by_default():
    r = run_pegbot("model", "--json")
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["calibration"] is None


def test_a_calibration_file_for_another_robot_is_a_usage_error(tmp_path):
    bad = tmp_path / "calibration.toml"
    bad.write_text("[servos.knee]\njoint_zero_horn_rad = 0.1\n")
    for args in (("model",), ("fk", "0", "1", "-1", "0")):
        r = run_pegbot(*args, "--calibration", bad)
        assert r.returncode == 2
        assert "servos.knee" in r.stderr and "Traceback" not in r.stderr
    r = run_pegbot("fk", "0", "1", "-1", "0", "--calibration", tmp_path / "missing.toml")
    assert r.returncode == 2 and "cannot read" in r.stderr


def test_the_board_and_the_gauge_are_written_as_pdfs(tmp_path):
    for what in ("board", "gauge"):
        out = tmp_path / f"{what}.pdf"
        r = run_pegbot("calibrate", what, "--out", out)
        assert r.returncode == 0, r.stderr
        assert out.read_bytes().startswith(b"%PDF")
    r = run_pegbot("calibrate", "gauge", "--out", tmp_path / "g.pdf", "--radius", "0.5")
    assert r.returncode == 2 and "--radius" in r.stderr


def test_calibrate_arm_without_a_robot_is_a_usage_error():
    r = run_pegbot("calibrate", "arm")
    assert r.returncode == 2 and "--port" in r.stderr


def test_the_printed_target_has_the_boards_rings_at_true_size(tmp_path):
    """The sheet rasterised at 100 dpi: along the row through the cross, the dark runs sit
    at the rings' radii and widths (within a pixel); the command writes a PDF."""
    import cv2

    from pegbot.commands.printouts import target_pdf as _target
    from pegbot.models.board import load_board

    board = load_board()
    png = tmp_path / "target.png"
    _target(png, board)
    img = cv2.imread(str(png), cv2.IMREAD_GRAYSCALE)
    mm_per_px = 297.0 / img.shape[0]
    row = img[img.shape[0] // 2, img.shape[1] // 2 :] < 128  # from the centre rightwards
    edges = np.flatnonzero(np.diff(row.astype(int)))
    runs = list(zip(edges[::2] + 1, edges[1::2] + 1, strict=False))
    rings = [(a, b) for a, b in runs if (b - a) * mm_per_px > 1.0]  # not the cross's hairline
    assert len(rings) == len(board.ring_centre_radii_m)
    for (a, b), r in zip(rings, board.ring_centre_radii_m, strict=True):
        assert abs((a + b) / 2 * mm_per_px - 1000 * r) < 2 * mm_per_px
        assert abs((b - a) * mm_per_px - 1000 * board.ring_width_m) < 2 * mm_per_px
    r = run_pegbot("calibrate", "target", "--out", tmp_path / "t.pdf", "--json")
    assert r.returncode == 0, r.stderr
    assert (tmp_path / "t.pdf").read_bytes()[:5] == b"%PDF-"
