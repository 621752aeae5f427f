"""The simulated camera's render engine: the choice (`$PEGBOT_RENDERER`), its errors, and
OpenGL against VTK on the mission's and the calibration's scenes (each engine in a process
of its own: one process never holds both)."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from pegbot.robot_io.sim import render

# the two engines' frames of the same scene, colour (grey levels) and depth (m)
MEAN_COLOUR_DIFF = 2.0
DEPTH_AGREE_SHARE = 0.99  # share of pixels with depth in both within DEPTH_TOL_M
DEPTH_TOL_M = 1e-3
CORNER_TOL_PX = 0.1  # the ChArUco corners found in both, median distance

_FRAME = r"""
import json, sys
import numpy as np
from pegbot.models import load_robot_params
from pegbot.models.charuco import load_charuco
from pegbot.models.scenario import Flaws, Scenario, TargetPlacement
from pegbot.perception.charuco import CharucoFinder
from pegbot.robot_io.sim.render import renderer
from pegbot.robot_io.sim.simulated import SimulatedStation

params = load_robot_params()
out = {"renderer": renderer()}
board = TargetPlacement(x=0.0, lateral=0.25, height=0.15, yaw=0.0, present=True)
# the kind world: the engines light a classroom's spot lamps differently (GL about 7%
# brighter at the board: docs/results.md), and GL casts no shadow before Drake 1.5x
for name, charuco in (("rings", None), ("charuco", load_charuco())):
    scenario = Scenario.kind(target=board, flaws=Flaws.ideal(), pixel_noise=0.0, depth_noise_m=0.0)
    station = SimulatedStation(params, scenario, charuco=charuco)
    station.wait(0.2)
    frame = station.read_frame()
    np.save(f"{sys.argv[1]}/{name}_color.npy", frame.color)
    np.save(f"{sys.argv[1]}/{name}_depth.npy", frame.depth_m)
    if charuco is not None:
        seen = CharucoFinder(charuco).find(frame.color)
        out["corners"] = {int(i): c.tolist() for i, c in zip(seen.ids, seen.corners_px)}
print(json.dumps(out))
"""


def _frames(tmp_path, engine):
    folder = tmp_path / engine
    folder.mkdir()
    env = dict(os.environ, PEGBOT_RENDERER=engine)
    r = subprocess.run([sys.executable, "-c", _FRAME, str(folder)], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    return folder, json.loads(r.stdout.strip().splitlines()[-1])


@pytest.fixture(scope="module")
def gl():
    ok, why = render.gl_works()
    if not ok:
        if os.environ.get("PEGBOT_REQUIRE_GL"):
            pytest.fail(f"OpenGL rendering is required (PEGBOT_REQUIRE_GL) but: {why}")
        pytest.skip(why)


def test_vtk_is_taken_when_asked(monkeypatch):
    monkeypatch.setenv(render.ENV, "vtk")
    assert render.renderer() == "vtk"


def test_an_unknown_engine_is_refused_with_the_names_that_work(monkeypatch):
    monkeypatch.setenv(render.ENV, "metal")
    with pytest.raises(render.RendererError, match="gl, vtk, auto"):
        render.renderer()


def test_gl_without_a_display_is_refused_and_auto_falls_back_to_vtk(monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.setenv(render.ENV, "gl")
    with pytest.raises(render.RendererError, match="DISPLAY"):
        render.renderer()
    monkeypatch.setenv(render.ENV, "auto")
    assert render.renderer() == "vtk"


def test_a_gl_engine_that_cannot_open_its_display_is_a_renderer_error(monkeypatch):
    """The probe passed, then Drake could not open the display: a RendererError (a device
    error: the commands print it and exit non-zero) that names the way out."""
    import pydrake.geometry

    def refuse(params):
        raise RuntimeError("Drake's could not open the X display DISPLAY=:99")

    monkeypatch.setattr(pydrake.geometry, "MakeRenderEngineGl", refuse)
    monkeypatch.setattr(render, "GL_RETRY_S", 0.0)
    with pytest.raises(
        render.RendererError, match="could not open the X display.*4 attempts.*PEGBOT_RENDERER=vtk"
    ):
        render.make_render_engine("gl", [])


def test_a_display_that_refuses_once_is_tried_again(monkeypatch):
    import pydrake.geometry

    calls = []

    def refuse_once(params):
        calls.append(params)
        if len(calls) == 1:
            raise RuntimeError("Drake's could not open the X display DISPLAY=:99")
        return "engine"

    monkeypatch.setattr(pydrake.geometry, "MakeRenderEngineGl", refuse_once)
    monkeypatch.setattr(render, "GL_RETRY_S", 0.0)
    assert render.make_render_engine("gl", []) == "engine"
    assert len(calls) == 2


@pytest.mark.slow
def test_gl_draws_the_scenes_as_vtk_does(tmp_path, gl):
    gl_dir, gl_out = _frames(tmp_path, "gl")
    vtk_dir, vtk_out = _frames(tmp_path, "vtk")
    assert (gl_out["renderer"], vtk_out["renderer"]) == ("gl", "vtk")
    for name in ("rings", "charuco"):
        a = np.load(gl_dir / f"{name}_color.npy").astype(float)
        b = np.load(vtk_dir / f"{name}_color.npy").astype(float)
        assert np.abs(a - b).mean() < MEAN_COLOUR_DIFF, name
        za, zb = np.load(gl_dir / f"{name}_depth.npy"), np.load(vtk_dir / f"{name}_depth.npy")
        both = (za > 0) & (zb > 0)
        assert both.sum() > 0.9 * max((za > 0).sum(), (zb > 0).sum()), name
        assert np.mean(np.abs(za[both] - zb[both]) < DEPTH_TOL_M) > DEPTH_AGREE_SHARE, name
    common = sorted(set(gl_out["corners"]) & set(vtk_out["corners"]))
    assert len(common) >= 0.9 * max(len(gl_out["corners"]), len(vtk_out["corners"]))
    d = [np.hypot(*np.subtract(gl_out["corners"][i], vtk_out["corners"][i])) for i in common]
    assert np.median(d) < CORNER_TOL_PX


_BOX = r"""
import json
import numpy as np
from pydrake.systems.sensors import CameraInfo
from pegbot.robot_io.sim.render import BoxScene, renderer

scene = BoxScene(renderer(), CameraInfo(64, 48, 60.0, 60.0, 32.0, 24.0), [], (4.0, 4.0, 0.1))
empty, filled = (scene.color(z).data[..., :3].copy() for z in (-1.0, 1.0))
clear = empty[0, 0]
print(json.dumps([float(np.all(img == clear, axis=-1).mean()) for img in (empty, filled)]))
"""


def test_the_box_scene_is_empty_behind_the_camera_and_fills_the_view_in_front():
    env = dict(os.environ, PEGBOT_RENDERER="vtk")
    r = subprocess.run([sys.executable, "-c", _BOX], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr[-2000:]
    clear_share = json.loads(r.stdout.strip().splitlines()[-1])
    assert clear_share == [1.0, 0.0]
