"""The Rerun viewer's file (`--viz-save RUN.rrd`) read back with Rerun's own reader: the
arm from the URDF with its joints moved, the camera's frustum with its images and the
detections on them, commanded and echoed joints as plots; without the extra, exit 2."""

import os

import pytest

from tests.conftest import run_pegbot


def entity_rows(path):
    from rerun.chunk import RrdReader

    rows: dict[str, int] = {}
    for chunk in RrdReader(path).stream().to_chunks():
        rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
    return rows


@pytest.mark.slow
def test_viz_save_holds_the_arm_the_camera_and_the_joints(tmp_path, params):
    pytest.importorskip("rerun")
    rrd, mcap = tmp_path / "run.rrd", tmp_path / "run.mcap"
    r = run_pegbot("sim", "--viz-save", rrd, "--record", mcap, "--json", timeout=600)
    assert r.returncode == 0, r.stderr
    assert f"frames to {rrd}" in r.stderr and f"frames to {mcap}" in r.stderr
    rows = entity_rows(rrd)
    from tests.pegbot.recording.test_recording import read_all

    _, msgs = read_all(mcap)
    frames = len(msgs["/camera/color/image_raw"])
    assert rows["/camera/color"] == frames and rows["/camera/depth"] == frames  # every frame, as recorded
    assert rows["/camera"] == 1  # the frustum (pinhole) at the mount
    assert rows["/camera/color/rings"] == len(msgs["/pegbot/detections"])
    assert any(p.startswith("/pegbot_arm/visual_geometries/link4") for p in rows)  # the URDF's links
    for name in params.joint_names:
        assert rows[f"/transforms/{name}"] == len(msgs["/joint_states"])  # each joint moved by its echo
        # the plots: one row per echo and per command, after the series' style (static)
        assert rows[f"/joints/{name}/echoed"] == len(msgs["/joint_states"]) + 1
        assert rows[f"/joints/{name}/commanded"] == len(msgs["/joint_commands"]) + 1
    assert rows["/events"] == len(msgs["/pegbot/events"])


def test_viz_without_the_extra_is_exit_2_naming_it(tmp_path):
    stub = tmp_path / "stub" / "rerun"
    stub.mkdir(parents=True)
    (stub / "__init__.py").write_text("raise ImportError('no rerun here')\n")
    env = {"PYTHONPATH": str(stub.parent) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    for args in (
        ("sim", "--viz"),
        ("sim", "--viz-save", str(tmp_path / "r.rrd")),
        ("calibrate", "arm", "--sim", "--viz"),
    ):
        r = run_pegbot(*args, env=env)
        assert r.returncode == 2 and "pegbot[viz]" in r.stderr and "Traceback" not in r.stderr, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1
    assert not (tmp_path / "r.rrd").exists()


def test_viz_without_a_display_says_so_instead_of_blocking():
    pytest.importorskip("rerun")
    env = {k: v for k, v in os.environ.items() if k not in ("DISPLAY", "WAYLAND_DISPLAY")}
    import subprocess
    import sys

    r = subprocess.run(
        [sys.executable, "-m", "pegbot", "sim", "--viz"], capture_output=True, text=True, timeout=120, env=env
    )
    assert r.returncode == 2 and "needs a display" in r.stderr and "--viz-save" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
