"""The wheel as a user installs it: one `pegbot` namespace with its data and firmware inside,
run from a folder outside the checkout, in a fresh virtual environment (not editable)."""

import json
import os
import shutil
import subprocess
import sys
import sysconfig
import zipfile
from pathlib import Path

import cv2
import pytest

from pegbot.models.board import load_board
from pegbot.perception.sources import write_depth
from pegbot.perception.synthetic import ViewOptions, look_at_board, render_view
from tests.conftest import require_toolchain

ROOT = Path(__file__).resolve().parents[1]
HOLE_TOL_M = 0.002


@pytest.fixture(scope="module")
def wheel(tmp_path_factory) -> Path:
    """The wheel, built from a copy of the sources (setuptools writes build/ beside them)."""
    out = tmp_path_factory.mktemp("wheel")
    src = out / "src"
    junk = (".git", ".venv", "build", "out", "*.egg-info", "__pycache__", ".pytest_cache", ".ruff_cache")
    shutil.copytree(ROOT, src, ignore=shutil.ignore_patterns(*junk))
    r = subprocess.run(
        [sys.executable, "-m", "pip", "wheel", "--no-deps", "-q", "-w", str(out), str(src)],
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    (whl,) = out.glob("pegbot-*.whl")
    return whl


@pytest.fixture(scope="module")
def venv(wheel, tmp_path_factory) -> Path:
    """A fresh venv with the wheel installed; its dependencies come from this environment's
    site-packages (a path entry, so that this environment's editable hook is not run)."""
    env = tmp_path_factory.mktemp("venv")
    subprocess.run([sys.executable, "-m", "venv", "--without-pip", str(env)], check=True, timeout=120)
    py = env / "bin" / "python"
    purelib = subprocess.run(
        [py, "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
        capture_output=True,
        text=True,
        check=True,
    ).stdout.strip()
    Path(purelib, "deps.pth").write_text(sysconfig.get_paths()["purelib"] + "\n")
    r = subprocess.run(
        [sys.executable, "-m", "pip", "--python", str(py), "install", "--no-deps", "-q", str(wheel)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    return env


def run_in(venv: Path, cwd: Path, *args, timeout=300):
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    return subprocess.run(
        [str(venv / "bin" / args[0]), *map(str, args[1:])],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
        env=env,
    )


def test_the_wheel_holds_one_namespace_with_its_data(wheel):
    names = zipfile.ZipFile(wheel).namelist()
    assert {n.split("/")[0] for n in names if not n.startswith("pegbot-")} == {"pegbot"}
    for path in (
        "pegbot/models/robots/tracked4r/robot.toml",
        "pegbot/models/robots/tracked4r/arm.urdf",
        "pegbot/models/robots/tracked4r/car.urdf",
        "pegbot/models/robots/lekiwi/robot.toml",
        "pegbot/models/robots/lekiwi/so101.urdf",
        "pegbot/models/robots/lekiwi/base.urdf",
        "pegbot/models/data/board.toml",
        "pegbot/robot_io/hardware/firmware/Makefile",
        "pegbot/robot_io/hardware/firmware/pegbot_fw/pegbot_fw.ino",
        "pegbot/robot_io/hardware/firmware/emulator/Makefile",
        "pegbot/robot_io/hardware/firmware/emulator/harness.c",
        "pegbot/robot_io/hardware/PROTOCOL.md",
    ):
        assert path in names


def test_the_wheel_holds_every_module_of_the_sources(wheel):
    """A package left out of pyproject.toml's list installs without a word, and fails only
    when imported: every .py file of the five folders is in the wheel, under pegbot/."""
    names = set(zipfile.ZipFile(wheel).namelist())
    folders = {"models": "pegbot/models", "planning": "pegbot/planning", "perception": "pegbot/perception"}
    folders |= {"robot_io": "pegbot/robot_io", "pegbot": "pegbot"}
    missing = [
        f"{installed}/{path.relative_to(ROOT / folder)}"
        for folder, installed in folders.items()
        for path in (ROOT / folder).rglob("*.py")
        if "__pycache__" not in path.parts and f"{installed}/{path.relative_to(ROOT / folder)}" not in names
    ]
    assert missing == []


@pytest.mark.slow
def test_installed_commands_run_outside_the_checkout(venv, tmp_path, params):
    r = run_in(venv, tmp_path, "python", "-c", "import models")
    assert r.returncode != 0 and "ModuleNotFoundError" in r.stderr
    r = run_in(venv, tmp_path, "python", "-c", "import pegbot.models as m; print(m.__file__)")
    assert r.returncode == 0 and str(venv) in r.stdout, (r.stdout, r.stderr)

    r = run_in(
        venv, tmp_path, "python", "-c", "import pegbot.runs.sim_run, pegbot.evaluation, pegbot.stations"
    )
    assert r.returncode == 0, r.stderr
    r = run_in(
        venv, tmp_path, "pegbot", "plan", "--hole", "0", "-0.25", "0.05", "--axis", "0", "-1", "0", "--json"
    )
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["feasible"]

    view = render_view(
        params.camera.intrinsics, load_board(), look_at_board(0.2, 0.1), ViewOptions(supersample=2)
    )
    cv2.imwrite(str(tmp_path / "color.png"), view.color)
    write_depth(tmp_path / "depth.png", view.depth_m)
    r = run_in(venv, tmp_path, "pegbot", "detect", "color.png", "--depth", "depth.png", "--json")
    assert r.returncode == 0, r.stderr
    found = json.loads(r.stdout)
    assert found["found"]
    assert max(abs(a - b) for a, b in zip(found["target"]["p_C"], view.p_C_true, strict=True)) < HOLE_TOL_M


@pytest.mark.slow
def test_installed_emulate_builds_into_the_user_cache(venv, tmp_path):
    require_toolchain()
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    env["PEGBOT_CACHE_DIR"] = str(tmp_path / "my cache")  # make splits at a space: built anyway
    proc = subprocess.Popen(
        [str(venv / "bin" / "pegbot"), "emulate"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp_path,
        env=env,
    )
    try:
        line = proc.stdout.readline()
        assert line.startswith("PTY /dev/"), proc.stderr.read() if proc.poll() is not None else line
    finally:
        proc.terminate()
        proc.wait(timeout=30)
    # the harness went with it: no process is left running the build in tmp_path
    left = [p for p in Path("/proc").glob("[0-9]*") if str(tmp_path) in _cmdline(p)]
    assert not left, [_cmdline(p) for p in left]
    assert list((tmp_path / "my cache").glob("firmware-*/firmware/pegbot_fw.elf"))
    assert list((tmp_path / "my cache").glob("firmware-*/emulator/harness"))
    site = Path(sysconfig.get_paths()["purelib"].replace(sys.prefix, str(venv)))
    assert not list(site.glob("pegbot/robot_io/hardware/firmware/**/build"))


def _cmdline(proc_dir: Path) -> str:
    try:
        return (proc_dir / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
    except OSError:
        return ""
