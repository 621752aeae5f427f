"""Every example runs and does what its docstring says."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent


def run_example(name, *args, timeout=600):
    return subprocess.run(
        [sys.executable, str(ROOT / "examples" / name), *args],
        capture_output=True,
        text=True,
        timeout=timeout,
    )


@pytest.mark.slow
def test_plan_and_verify(tmp_path):
    r = run_example("plan_and_verify.py", "--out", str(tmp_path), "--workspace")
    assert r.returncode == 0, r.stderr
    assert "verification passed" in r.stdout
    assert "pitch -0.2: 100%" in r.stdout and "pitch +0.2: 100%" in r.stdout
    for name in ("plan.png", "plan.json", "workspace.png"):
        assert (tmp_path / name).stat().st_size > 1000


def test_examples_have_docstring_argparse_and_main():
    for path in (ROOT / "examples").glob("*.py"):
        text = path.read_text()
        assert text.lstrip().startswith('"""'), path
        assert "argparse" in text and "def main(" in text and '__name__ == "__main__"' in text, path


def test_detect_target_synthetic(tmp_path):
    r = run_example("detect_target.py", "--annotate", str(tmp_path / "ann.png"))
    assert r.returncode == 0, r.stderr
    assert "centre error" in r.stdout and "p_B" in r.stdout
    err_px = float(r.stdout.split("centre error ")[1].split()[0])
    err_mm = float(r.stdout.split("position error ")[1].split()[0])
    assert err_px < 0.6 and err_mm < 2.0


@pytest.mark.slow
def test_mission_sim(tmp_path):
    scn = tmp_path / "s.toml"
    scn.write_text("[target]\nx = 0.35\n")
    r = run_example("mission_sim.py", "--scenario", str(scn), "--log", str(tmp_path / "run.jsonl"))
    assert r.returncode == 0, r.stderr
    assert "success: True" in r.stdout and "hole estimate error" in r.stdout


@pytest.mark.slow
def test_preview_meshcat(tmp_path):
    out = tmp_path / "preview.html"
    r = run_example("preview_meshcat.py", "--out", str(out))
    assert r.returncode == 0, r.stderr
    html = out.read_text()
    assert "wrote" in r.stdout and len(html) > 100_000
    assert "meshcat" in html.lower() and "animation" in html.lower()


@pytest.mark.slow
def test_execute_on_servos_on_the_emulated_uno(tmp_path):
    from pegbot.robot_io.hardware.protocol import PROTOCOL_VERSION
    from tests.conftest import require_toolchain

    require_toolchain()
    log = tmp_path / "lines.jsonl"
    r = run_example("execute_on_servos.py", "--log", str(log))
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"pegbot-fw protocol {PROTOCOL_VERSION}: played" in r.stdout and "MISMATCH" not in r.stderr
    assert "received exactly the" in r.stdout
    n = int(r.stdout.split("played ")[1].split()[0])
    records = [json.loads(line) for line in log.read_text().splitlines()]
    sent = [r for r in records if r["dir"] == "tx" and r["line"].split()[1:2] == ["S"]]
    assert len(sent) >= n  # every frame went out as an S line (retries may add some)


@pytest.mark.slow
def test_calibrate_arm_sim(tmp_path):
    out = tmp_path / "calibration.toml"
    r = run_example("calibrate_arm_sim.py", "--out", str(out))
    assert r.returncode == 0, r.stderr
    assert "joint offsets (deg)" in r.stdout and out.is_file()


@pytest.mark.slow
def test_firmware_fault(tmp_path):
    from tests.conftest import require_toolchain

    require_toolchain()
    log = tmp_path / "run.jsonl"
    r = run_example("firmware_fault.py", "--fault", "unplug", "--at", "2.5", "--log", str(log))
    assert r.returncode == 0, r.stderr
    assert "DeviceLostError" in r.stdout and "car stopped after" in r.stdout
    stopped = float(r.stdout.split("car stopped after ")[1].split()[0])
    assert stopped <= 0.6
    assert json.loads(log.read_text().splitlines()[-1])["event"] == "judged"
