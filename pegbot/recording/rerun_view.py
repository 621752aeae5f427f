"""The live viewer (Rerun, the optional extra pegbot[viz]): the arm from its URDF moved by
the echoed joints, the camera's frustum at the calibrated mount with the colour and depth
images, the detected rings and the peg's mask drawn on them, commanded against echoed
joints as plots (rad), the run log and the serial lines. A sink of `RunTap`; shown in a
spawned viewer, or saved to an .rrd file (its chunks compacted by Rerun's own optimizer).
Two timelines: the station's clock (s from the run's start) and the wall clock."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from pegbot.exceptions import UsageError
from pegbot.models import RobotParams
from pegbot.recording.topics import CAMERA_OPTICAL

EXTRA = "pegbot[viz]"
TIMELINE = "run_time"
WALL_TIMELINE = "wall_time"
RRD_OPTIMIZE_TIMEOUT_S = 120.0  # Rerun's optimizer on a saved run (some 0.7 s for 40 MB)
RING_POINTS = 48  # a ring drawn as a closed line of this many points (px)


def require_viz_extra(flag: str = "--viz") -> None:
    try:
        import rerun  # noqa: F401
    except ImportError:
        raise UsageError(f"{flag} needs the optional extra: pip install '{EXTRA}'") from None


def ring(u: float, v: float, r: float) -> np.ndarray:
    a = np.linspace(0.0, 2 * np.pi, RING_POINTS + 1)
    return np.stack([u + r * np.cos(a), v + r * np.sin(a)], axis=-1)


VIEWER_PORT = 9876  # where a spawned Rerun viewer listens (127.0.0.1)
VIEWER_START_S = 10.0  # a viewer not listening by then did not start


def spawn_viewer(rec) -> None:
    """Start a Rerun viewer and stream `rec` to it: the one installed beside this Python (a
    venv's bin, which need not be on PATH) first. Without a display, or a viewer that is not
    listening within VIEWER_START_S, a UsageError (the run would block on it)."""
    import os
    import shutil
    import socket
    import sys
    import time

    hint = "--viz-save RUN.rrd writes a file instead"
    if sys.platform.startswith("linux") and not (
        os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY")
    ):
        raise UsageError(f"--viz needs a display for the Rerun viewer (no DISPLAY); {hint}")
    here = os.path.dirname(sys.executable)
    if shutil.which("rerun", path=here) and here not in os.environ.get("PATH", "").split(os.pathsep):
        os.environ["PATH"] = here + os.pathsep + os.environ.get("PATH", "")
    try:
        rec.spawn(port=VIEWER_PORT)
    except Exception as e:  # whatever the viewer's launcher raises
        first = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise UsageError(f"cannot start the Rerun viewer ({first}); {hint}") from None
    deadline = time.monotonic() + VIEWER_START_S
    while True:
        try:
            socket.create_connection(("127.0.0.1", VIEWER_PORT), timeout=0.5).close()
            return
        except OSError:
            if time.monotonic() > deadline:
                rec.disconnect()
                raise UsageError(
                    f"the Rerun viewer did not start within {VIEWER_START_S:.0f} s; {hint}"
                ) from None
            time.sleep(0.2)


class RerunView:
    """A Rerun recording of the run: saved to `save` (.rrd) or, without, streamed to a
    viewer it spawns."""

    def __init__(self, params: RobotParams, save: Path | str | None = None):
        import rerun as rr
        from rerun.urdf import UrdfTree

        self.rr, self.params = rr, params
        self.rec = rr.RecordingStream("pegbot")
        self.path = None if save is None else Path(save)
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self.rec.save(self.path)
        else:
            spawn_viewer(self.rec)
        self._clock = None
        self._start_ns = time.time_ns()
        self._closed = False
        self._last_frame_t = None
        self.frames = 0
        self.rec.log_file_from_path(params.arm_urdf, static=True)
        tree = UrdfTree.from_file_path(params.arm_urdf)
        self._joints = {j.name: j for j in tree.joints() if j.name in params.joint_names}
        X = np.asarray(params.camera.X_EC)
        self.rec.log(
            "transforms/camera",
            rr.Transform3D(
                translation=X[:3, 3],
                mat3x3=X[:3, :3],
                parent_frame=params.tool_frame,
                child_frame=CAMERA_OPTICAL,
            ),
            static=True,
        )
        cam = params.camera.intrinsics
        self.rec.log(
            "camera",
            rr.Pinhole(image_from_camera=cam.K, width=cam.width, height=cam.height),
            rr.CoordinateFrame(CAMERA_OPTICAL),
            static=True,
        )
        for name in params.joint_names:
            self.rec.log(
                f"joints/{name}/commanded", rr.SeriesLines(names=f"{name} commanded (rad)"), static=True
            )
            self.rec.log(f"joints/{name}/echoed", rr.SeriesLines(names=f"{name} echoed (rad)"), static=True)

    def set_clock(self, clock) -> None:
        self._clock = clock

    def _at(self, t: float | None = None) -> None:
        """Log what follows at `t` (s on the station's clock; now by default), on the run's
        timeline and on the wall clock from the run's start."""
        if t is None:
            t = 0.0 if self._clock is None else float(self._clock())
        self.rec.set_time(TIMELINE, duration=t)
        self.rec.set_time(WALL_TIMELINE, timestamp=np.datetime64(self._start_ns + int(round(t * 1e9)), "ns"))

    def frame(self, frame, depth_counts: np.ndarray | None = None) -> None:
        """A frame the mission read, once, with its depth in Z16 counts (None: none)."""
        if frame is None or frame.t == self._last_frame_t:
            return
        self._last_frame_t = frame.t
        rr = self.rr
        self._at(frame.t)
        h, w = frame.color.shape[:2]
        # as a flat buffer: Rerun takes it as it is (7 times quicker than converting the array)
        colour = rr.Image(bytes=frame.color.reshape(-1), width=w, height=h, color_model="BGR", datatype="U8")
        self.rec.log("camera/color", colour)
        if depth_counts is not None:
            self.rec.log(
                "camera/depth", rr.DepthImage(depth_counts, meter=1.0 / self.params.camera.depth_unit_m)
            )
        self.frames += 1

    def sighting(self, frame, det, m, phase, phase_index: int = -1) -> None:
        from pegbot.perception.peg import peg_ignore_mask

        rr = self.rr
        self._at(frame.t)
        rings = [ring(c.u, c.v, c.r) for c in det.circles]
        self.rec.log("camera/color/rings", rr.LineStrips2D(rings, colors=[(255, 200, 0)] * len(rings)))
        if det.target is not None:
            self.rec.log(
                "camera/color/target",
                rr.Points2D([det.target.uv], radii=4.0, colors=[(0, 255, 0) if m else (255, 0, 0)]),
            )
        self.rec.log("camera/color/peg", rr.SegmentationImage(peg_ignore_mask(frame.color).astype(np.uint8)))

    def visual_sighting(self, frame, det, hole, phase_index: int = -1) -> None:
        self.sighting(frame, det, hole, "visual", phase_index)

    def joints(self, q) -> None:
        self._at()
        rr = self.rr
        for name, value in zip(self.params.joint_names, np.asarray(q, dtype=float), strict=True):
            self.rec.log(f"joints/{name}/echoed", rr.Scalars(float(value)))
            joint = self._joints.get(name)
            if joint is not None:
                self.rec.log(f"transforms/{name}", joint.compute_transform(float(value), clamp=False))

    def command(self, q, counts) -> None:
        self._at()
        for name, value in zip(self.params.joint_names, np.asarray(q, dtype=float), strict=True):
            self.rec.log(f"joints/{name}/commanded", self.rr.Scalars(float(value)))

    def base(self, v) -> None:
        """The base's command: a speed (m/s), or a holonomic base's twist (vx, vy m/s, wz rad/s)."""
        self._at()
        twist = np.atleast_1d(np.asarray(v, dtype=float))
        if twist.size == 1:
            self.rec.log("car/speed", self.rr.Scalars(float(twist[0])))
        else:
            for name, value in zip(("vx", "vy", "wz"), twist, strict=False):
                self.rec.log(f"car/{name}", self.rr.Scalars(float(value)))

    def event(self, rec: dict) -> None:
        self._at()
        self.rec.log("events", self.rr.TextLog(json.dumps(rec, default=str)))

    def serial(self, rec: dict) -> None:
        self._at()
        self.rec.log("serial", self.rr.TextLog(f"{rec['dir']} {rec['line']}"))

    def close(self):
        """Flush (and, saving, finish the file and compact it); returns the .rrd path (None:
        spawned)."""
        if not self._closed:
            self._closed = True
            self.rec.flush()
            if self.path is not None:
                self.rec.disconnect()
                optimize_rrd(self.path)
        return self.path


def optimize_rrd(path: Path) -> bool:
    """Compact a saved .rrd's chunks in place with Rerun's own `rerun rrd optimize`, as
    `rerun rrd stats` advises (the file is replaced only by a whole result); False, the file
    left as written, where that fails."""
    tmp = path.with_name(f".{path.name}.{os.getpid()}.optimized")
    cmd = [sys.executable, "-m", "rerun", "rrd", "optimize", str(path), "-o", str(tmp)]
    try:
        done = subprocess.run(cmd, capture_output=True, timeout=RRD_OPTIMIZE_TIMEOUT_S, env=_quiet_rerun())
    except (OSError, subprocess.SubprocessError):
        tmp.unlink(missing_ok=True)
        return False
    if done.returncode != 0 or not tmp.is_file():
        tmp.unlink(missing_ok=True)
        return False
    os.replace(tmp, path)
    return True


def _quiet_rerun() -> dict:
    """The environment for Rerun's command line: no analytics notice, no log lines."""
    return {**os.environ, "RERUN_ANALYTICS": "0", "RUST_LOG": "error"}
