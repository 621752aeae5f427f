"""The simulated camera's render engine: Drake's RenderEngineGl (OpenGL through GLX, so an
X display is needed; Mesa's llvmpipe renders it in software) or RenderEngineVtk (needs no
display). Both draw the project's scenes alike (lit, untextured geometry: the ring board,
the ChArUco print, the car and the arm); GL's colour and depth passes cost a fraction of
VTK's here (its colour pass, shaded by llvmpipe, is the larger: 10-20 ms for a full view).

The choice is `$PEGBOT_RENDERER`: "gl", "vtk" or "auto" (the default): GL when an X display
is set and an OpenGL context can be made on it, else VTK. The probe runs in a child process
(a failing GLX call ends the process it is made in) once per process tree: its answer is
written back to the environment, which the evaluation's workers inherit. One process never
holds both engines: GL fails to make its context current once VTK has made its own.
"""

from __future__ import annotations

import os
import subprocess
import sys
import time

from pegbot.robot_io.exceptions import RobotIOError

ENV = "PEGBOT_RENDERER"
RENDERERS = ("gl", "vtk")
PROBE_TIMEOUT_S = 60.0
# Xvfb has refused a display connection now and then (three times in two days' runs, each
# time with the next process accepted): GL's display is opened this many times, the first
# wait this long (s), each next one twice as long (0.5 + 1 + 2 s in all)
GL_OPEN_ATTEMPTS = 4
GL_RETRY_S = 0.5
_CHECKED = "PEGBOT_RENDERER_GL_DISPLAY"  # the display GL was found to work on
SHADOW_MAP_PX = 1024  # the shadow map's side (px)


class RendererError(RobotIOError):
    """The requested render engine cannot be used here."""

    def __init__(self, requested: str, reason: str):
        self.requested, self.reason = requested, reason
        super().__init__(
            f"render engine {requested!r} cannot be used: {reason}; set {ENV}=vtk (no display needed), "
            f"or =auto to take GL only where it works"
        )


def gl_works() -> tuple[bool, str]:
    """Whether RenderEngineGl renders on this machine's X display, and why not."""
    if not os.environ.get("DISPLAY"):
        return False, "no X display (DISPLAY is not set; start one, e.g. `Xvfb :99 &` and DISPLAY=:99)"
    try:
        r = subprocess.run(
            [sys.executable, "-m", __name__], capture_output=True, text=True, timeout=PROBE_TIMEOUT_S
        )
    except subprocess.TimeoutExpired:
        return False, f"the OpenGL probe did not finish within {PROBE_TIMEOUT_S:g} s"
    if r.returncode == 0 and r.stdout.strip().endswith("ok"):
        return True, ""
    last = (r.stderr.strip().splitlines() or [f"exit status {r.returncode}"])[-1]
    return False, f"no OpenGL context on display {os.environ['DISPLAY']} ({last})"


def renderer() -> str:
    """The render engine this process uses, "gl" or "vtk" (see the module's docstring).
    Raises RendererError for an unknown name, or "gl" asked for where it cannot work."""
    asked = os.environ.get(ENV, "auto").strip().lower() or "auto"
    if asked not in (*RENDERERS, "auto"):
        raise RendererError(asked, f"unknown (one of {', '.join(RENDERERS)}, auto)")
    if asked == "vtk":
        return "vtk"
    display = os.environ.get("DISPLAY", "")
    if os.environ.get(_CHECKED) == display and asked == "gl":
        return "gl"  # probed by this process or its parent, on this display
    ok, why = gl_works()
    if not ok and asked == "gl":
        raise RendererError("gl", why)
    chosen = "gl" if ok else "vtk"
    os.environ[ENV] = chosen  # children (the evaluation's workers) need not probe again
    if ok:
        os.environ[_CHECKED] = display
    return chosen


def shadows_supported(name: str) -> bool:
    """Whether render engine `name` casts shadows in this Drake: VTK's always has; GL's
    since Drake 1.5x (RenderEngineGlParams.cast_shadows)."""
    from pydrake.geometry import RenderEngineGlParams

    return name == "vtk" or hasattr(RenderEngineGlParams(), "cast_shadows")


def make_render_engine(name: str, lights, shadows: bool = False):
    """A new render engine of `name` ("gl" or "vtk") with `lights` (LightParameter list),
    casting shadows (of its spot and directional lights) when `shadows` and the engine can
    (`shadows_supported`). RendererError when GL cannot open its display or context here
    in GL_OPEN_ATTEMPTS tries (the probe found it working, but the display may have gone or
    refused this process since)."""
    from pydrake.geometry import (
        MakeRenderEngineGl,
        MakeRenderEngineVtk,
        RenderEngineGlParams,
        RenderEngineVtkParams,
    )

    shadows = bool(shadows) and shadows_supported(name)
    if name != "gl":
        return MakeRenderEngineVtk(
            RenderEngineVtkParams(lights=lights, cast_shadows=shadows, shadow_map_size=SHADOW_MAP_PX)
        )
    params = RenderEngineGlParams(lights=lights)
    if shadows:
        params.cast_shadows, params.shadow_map_size = True, SHADOW_MAP_PX
    for attempt in range(1, GL_OPEN_ATTEMPTS + 1):
        try:
            return MakeRenderEngineGl(params)
        except RuntimeError as e:  # Drake opens the display again on the next call
            error = e
            if attempt < GL_OPEN_ATTEMPTS:
                time.sleep(GL_RETRY_S * 2 ** (attempt - 1))
    raise RendererError("gl", f"{str(error).strip()} ({GL_OPEN_ATTEMPTS} attempts)") from error


class BoxScene:
    """One box (`size_m`, m) on a free body, seen by an RgbdSensor at the world origin that
    looks along +z, rendered by a new engine `name` ("gl" or "vtk") in `lights`
    (LightParameter list) at `info` (Drake's CameraInfo): the probe's frame and the station
    benchmark's reference views."""

    def __init__(self, name: str, info, lights, size_m=(1.0, 1.0, 0.1), far_m: float = 10.0):
        from pydrake.geometry import (
            Box,
            ClippingRange,
            ColorRenderCamera,
            DepthRange,
            DepthRenderCamera,
            RenderCameraCore,
        )
        from pydrake.math import RigidTransform
        from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
        from pydrake.multibody.tree import SpatialInertia
        from pydrake.systems.framework import DiagramBuilder
        from pydrake.systems.sensors import RgbdSensor

        builder = DiagramBuilder()
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
        self._box = plant.AddRigidBody("box", SpatialInertia.SolidBoxWithMass(1.0, *size_m))
        plant.RegisterVisualGeometry(self._box, RigidTransform(), Box(*size_m), "box", [0.6, 0.6, 0.6, 1.0])
        plant.Finalize()
        scene_graph.AddRenderer(name, make_render_engine(name, lights))
        core = RenderCameraCore(name, info, ClippingRange(0.01, far_m), RigidTransform())
        sensor = builder.AddSystem(
            RgbdSensor(
                scene_graph.world_frame_id(),
                RigidTransform(),
                ColorRenderCamera(core, False),
                DepthRenderCamera(core, DepthRange(0.02, 0.9 * far_m)),
            )
        )
        builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
        self._diagram = builder.Build()
        self._context = self._diagram.CreateDefaultContext()
        self._plant = plant
        self._plant_context = plant.GetMyMutableContextFromRoot(self._context)
        self._port = sensor.color_image_output_port()
        self._sensor_context = sensor.GetMyContextFromRoot(self._context)

    def color(self, z_m: float):
        """The colour image (ImageRgba8U) with the box's centre at z_m (m) along the view
        (behind the camera when negative)."""
        from pydrake.math import RigidTransform

        self._plant.SetFreeBodyPose(self._plant_context, self._box, RigidTransform([0.0, 0.0, z_m]))
        return self._port.Eval(self._sensor_context)


def _probe() -> None:
    """Render one small frame with RenderEngineGl and say "ok" (run as `python -m`)."""
    from pydrake.systems.sensors import CameraInfo

    BoxScene("gl", CameraInfo(32, 24, 30.0, 30.0, 16.0, 12.0), [], far_m=4.0).color(1.0)
    print("ok")


if __name__ == "__main__":
    _probe()


__all__ = [
    "ENV",
    "RENDERERS",
    "BoxScene",
    "RendererError",
    "gl_works",
    "make_render_engine",
    "renderer",
    "shadows_supported",
]
