"""A RealSense recording (librealsense's own format, written here by its software device)
played back as the camera: every frame in turn, not in real time, then the end; and
`pegbot run --camera FILE.db3` driving the mission on the emulated board from it."""

import numpy as np
import pytest

from tests.conftest import run_pegbot
from tests.pegbot.recording.test_recording import read_all, recorded  # noqa: F401  (the fixture)
from tests.perception.realsense_file import write_realsense_recording

FRAMES = 40


@pytest.fixture(scope="module")
def db3(recorded, params, tmp_path_factory):  # noqa: F811
    pytest.importorskip("pyrealsense2")
    from pegbot.recording import Recording

    d, _, _ = recorded
    with Recording(d / "run.mcap") as rec:
        pairs = [(color, depth) for _, color, depth in rec.frames()][:FRAMES]
    c = params.camera.intrinsics
    path = write_realsense_recording(
        tmp_path_factory.mktemp("rs") / "camera.db3", pairs, c.fx, c.fy, c.cx, c.cy
    )
    return path, pairs


@pytest.mark.slow
def test_playback_gives_every_frame_then_none(db3):
    from pegbot.perception.sources import RealSenseSource

    path, pairs = db3
    cam = RealSenseSource(playback=path)
    got = []
    while (f := cam.read(timeout_s=2.0)) is not None:
        got.append(f)
    cam.close()
    # the frames in order, each once; librealsense's matcher may hold back the first pair
    first = next(k for k, (color, _) in enumerate(pairs) if np.array_equal(color, got[0].color))
    assert first <= 1 and len(got) == len(pairs) - first
    for f, (color, depth) in zip(got, pairs[first:], strict=True):
        assert np.array_equal(f.color, color)
        assert f.depth_m.shape == depth.shape and np.count_nonzero(f.depth_m) > 0.5 * np.count_nonzero(depth)
    assert cam.depth_scale_m == pytest.approx(0.001)


@pytest.mark.slow
def test_run_drives_the_mission_from_a_realsense_recording(db3, emu, tmp_path):
    path, pairs = db3
    out = tmp_path / "run.mcap"
    r = run_pegbot(
        "run", "--port", emu.pty, "--camera", path, "--record", out, "--search-timeout", "2", timeout=300
    )
    assert r.returncode in (0, 1, 4), r.stderr  # the frames run out: a camera that stops (exit 4)
    assert "Traceback" not in r.stderr
    _, msgs = read_all(out)
    frames = msgs["/camera/color/image_raw"]
    assert 0 < len(frames) <= len(pairs)
    seen = [np.asarray(m.data).reshape(pairs[0][0].shape) for _, m in frames]
    first = next(k for k, (color, _) in enumerate(pairs) if np.array_equal(color, seen[0]))
    for img, (color, _) in zip(seen, pairs[first:], strict=False):
        assert np.array_equal(img, color)  # the recording's frames, in order


def test_record_camera_needs_the_realsense(tmp_path):
    r = run_pegbot("run", "--port", "/dev/null", "--camera", tmp_path, "--record-camera", tmp_path / "c.db3")
    assert r.returncode == 2 and "--camera realsense" in r.stderr
    r = run_pegbot("run", "--port", "/dev/null", "--record-camera", tmp_path / "c.txt")
    assert r.returncode == 2 and ".db3" in r.stderr and "Traceback" not in r.stderr
