"""`pegbot detect` through a subprocess, on files the test writes."""

import json
import subprocess
import sys

import cv2
import numpy as np
import pytest

from pegbot.models.board import load_board
from pegbot.perception.sources import write_depth
from pegbot.perception.synthetic import ViewOptions, look_at_board, render_view


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "pegbot", "detect", *args], capture_output=True, text=True, timeout=120
    )


@pytest.fixture(scope="module")
def files(tmp_path_factory, params):
    d = tmp_path_factory.mktemp("detect")
    view = render_view(
        params.camera.intrinsics, load_board(), look_at_board(0.2, 0.15), ViewOptions(supersample=2)
    )
    cv2.imwrite(str(d / "color.png"), view.color)
    cv2.imwrite(
        str(d / "gray.jpg"), cv2.cvtColor(view.color, cv2.COLOR_BGR2GRAY), [cv2.IMWRITE_JPEG_QUALITY, 95]
    )
    write_depth(d / "depth.png", view.depth_m)
    cv2.imwrite(str(d / "small_depth.png"), np.zeros((240, 320), np.uint16))
    (d / "junk.png").write_bytes(b"not a png")
    return d, view


def test_detect_json_with_depth(files):
    d, view = files
    r = run(str(d / "color.png"), "--depth", str(d / "depth.png"), "--json", "--annotate", str(d / "ann.png"))
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["found"] is True
    t = data["target"]
    assert np.linalg.norm(np.array(t["uv"]) - view.uv_true) < 0.6
    assert np.linalg.norm(np.array(t["p_C"]) - view.p_C_true) < 0.002
    assert len(t["radii_px"]) == 3 and 0 < t["confidence"] <= 1
    assert all(set(c) == {"uv", "r"} for c in data["circles"])
    assert data["elapsed_s"] > 0
    assert cv2.imread(str(d / "ann.png")) is not None


def test_detect_grey_jpeg_without_depth(files):
    d, _ = files
    for backend in ("hough", "opencv"):
        data = json.loads(run(str(d / "gray.jpg"), "--backend", backend, "--json").stdout)
        assert data["found"] is True
        assert "p_C" not in data["target"]


def test_no_target_is_not_an_error(tmp_path):
    cv2.imwrite(str(tmp_path / "blank.png"), np.full((480, 640, 3), 200, np.uint8))
    r = run(str(tmp_path / "blank.png"), "--json")
    assert r.returncode == 0
    data = json.loads(r.stdout)
    assert data["found"] is False and data["target"] is None


@pytest.mark.parametrize(
    "args",
    [
        ("junk.png",),
        ("missing.png",),
        ("color.png", "--depth", "small_depth.png"),
        ("color.png", "--depth", "color.png"),
    ],
)
def test_bad_files_exit_2(files, args):
    d, _ = files
    r = run(*[str(d / a) if a.endswith(".png") else a for a in args])
    assert r.returncode == 2
    assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
