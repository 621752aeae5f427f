"""Recording a run: `RunRecorder` turns what the mission sees and does into the
recording's messages (topics.py); `RunTap` hands it to each sink (the recorder, the
viewer), each on a thread of its own (`ThreadedSink`); `RecordingStation` passes every
station call through to the station it wraps and tells the tap of the frames read, the
commands sent and the echoed joints, on the station's clock (s)."""

from __future__ import annotations

import functools
import math
import subprocess
from pathlib import Path

import numpy as np

from pegbot.models import RobotParams
from pegbot.models.depth import z16_counts
from pegbot.models.servo_codec import ServoCodec
from pegbot.models.urdf_arm import chain, joint_transforms
from pegbot.recording import topics as T
from pegbot.recording.writer import McapRecorder, header, image_msg
from pegbot.robot_io.station import StationWrapper


def quaternions(R: np.ndarray) -> np.ndarray:
    """(x, y, z, w) rows of the rotation matrices R (N, 3, 3), in one call."""
    from scipy.spatial.transform import Rotation

    return Rotation.from_matrix(R).as_quat()


def model_record(params: RobotParams) -> dict:
    """The model a recording was made with: what replay must use to see the same (intrinsics
    px, the camera mount X_EC, the DH table m and rad, the files)."""
    cam = params.camera.intrinsics
    return {
        "params_file": str(params.file),
        "calibration_file": None if params.calibration_file is None else str(params.calibration_file),
        "joint_names": list(params.joint_names),
        "intrinsics": {k: getattr(cam, k) for k in ("width", "height", "fx", "fy", "cx", "cy")},
        "X_EC": params.camera.X_EC,
        "dh": {k: getattr(params.dh, k) for k in ("alpha", "a", "d")},
        "depth_unit_m": params.camera.depth_unit_m,
    }


@functools.cache
def _commit() -> str:
    """The checkout's commit pegbot runs from, asked of git once a process (a sweep's
    worker records many episodes)."""
    try:
        here = Path(__file__).resolve().parent
        commit = subprocess.run(
            ["git", "-C", str(here), "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        commit = ""
    return commit or "unknown (not a git checkout)"


def run_metadata(params: RobotParams) -> dict:
    """What a recording says of the run in its MCAP metadata record "pegbot": the pegbot
    version and commit (when run from a checkout), the Python and Drake, the robot and its
    files, and the command line."""
    import platform
    import sys

    from pegbot import __version__
    from pegbot.models.drake_compat import drake_version

    return {
        "version": __version__,
        "commit": _commit(),
        "python": platform.python_version(),
        "drake": drake_version(),
        "robot": params.name,
        "robot_toml": params.file,
        "calibration": params.calibration_file or "none",
        "parts": ", ".join(f"{role}={kind}" for role, kind in params.parts.items()),
        "command": " ".join(["pegbot", *sys.argv[1:]])
        if sys.argv and "pegbot" in sys.argv[0]
        else " ".join(sys.argv),
    }


class RunRecorder:
    """What a run records, into the MCAP file at `path`: the URDF and the model (latched),
    then every frame, command, echo, sighting, run-log record and serial line as they come,
    stamped on the station's clock (`attach`; before a station exists, at 0)."""

    def __init__(self, path: Path | str, params: RobotParams):
        self.params = params
        self.out = McapRecorder(path)
        self.store = self.out.store
        self._chain = chain(params.arm_urdf, params.base_frame, params.joint_names, params.tool_frame)
        self._clock = None
        self._last_frame_t = None
        self._x_odom, self._v, self._t_odom = 0.0, 0.0, 0.0
        self.frames = 0
        self.out.set_metadata("pegbot", **run_metadata(params))
        String = self.store.types["std_msgs/msg/String"]
        self.out.write(T.ROBOT_DESCRIPTION, String(data=Path(params.arm_urdf).read_text()), 0.0)
        self.out.write_json(T.PARAMS, model_record(params), 0.0)

    @property
    def path(self) -> Path:
        return self.out.path

    def now(self) -> float:
        return 0.0 if self._clock is None else float(self._clock())

    def set_clock(self, clock) -> None:
        """Stamp what follows on `clock()` (s): the station's."""
        self._clock = clock
        self._t_odom = clock()

    # ------------------------------------------------------------------ records
    def event(self, rec: dict) -> None:
        if rec.get("event") == "scenario":  # what the run was, in the file's metadata too
            self.out.set_metadata("pegbot", seed=rec.get("seed"), p_WH=list(rec.get("p_WH") or []))
        self.out.write_json(T.EVENTS, rec, self.now())

    def serial(self, rec: dict) -> None:
        self.out.write_json(T.SERIAL, rec, self.now())

    def sighting(self, frame, det, m, phase: str | None, phase_index: int = -1) -> None:
        """One sighted frame (the mission's sight listener)."""
        self.out.write_json(T.DETECTIONS, self.sighting_record(frame, det, m, phase, phase_index), frame.t)

    def visual_sighting(self, frame, det, hole, phase_index: int = -1) -> None:
        """One frame of the visual approach: the rings found (px) and the hole in C (m)."""
        self.out.write_json(T.DETECTIONS, self.visual_record(frame, det, hole, phase_index), frame.t)

    @staticmethod
    def visual_record(frame, det, hole, phase_index: int) -> dict:
        """A visual approach's sighting as recorded: the rings (px), the hole in the camera
        frame C (m) when it was found."""
        rec = RunRecorder.sighting_record(frame, det, None, "visual", phase_index)
        rec["p_C_m"] = None if hole is None else hole.p_C
        rec["n_C"] = None if hole is None else hole.n_C
        return rec

    @staticmethod
    def sighting_record(frame, det, m, phase: str | None, phase_index: int) -> dict:
        """A sighting as recorded: the rings found (px), and the hole in B (m) with the
        angles (rad) it was carried there with, when it was."""
        tgt = det.target
        return {
            "frame_t": frame.t,
            "phase": phase,
            "phase_index": phase_index,
            "found": bool(det.found),
            "circles_px": [[c.u, c.v, c.r] for c in det.circles],
            "uv_px": None if tgt is None else tgt.uv,
            "radii_px": None if tgt is None else list(tgt.radii_px),
            "confidence": None if tgt is None else tgt.confidence,
            "q_rad": None if m is None else m.q,
            "p_B_m": None if m is None else m.p_B,
            "n_B": None if m is None else m.n_B,
            "offset_m": None if m is None else m.offset_m,
        }

    def frame(self, frame, depth_counts: np.ndarray | None = None) -> None:
        """A frame the mission read, once: its colour, its aligned depth in counts of the Z16
        unit (`depth_counts`, None: no depth), the colour camera's intrinsics."""
        if frame is None or frame.t == self._last_frame_t:
            return
        self._last_frame_t = frame.t
        st, t = self.store, frame.t
        self.out.write(T.COLOR, image_msg(st, frame.color, "bgr8", t, T.CAMERA_OPTICAL), t)
        if depth_counts is not None:
            self.out.write(T.DEPTH, image_msg(st, depth_counts, "16UC1", t, T.CAMERA_OPTICAL), t)
        self.out.write(T.CAMERA_INFO, self._camera_info(t, frame.color.shape), t)
        self.frames += 1

    def _camera_info(self, t: float, shape):
        c = self.params.camera.intrinsics
        CameraInfo = self.store.types["sensor_msgs/msg/CameraInfo"]
        RegionOfInterest = self.store.types["sensor_msgs/msg/RegionOfInterest"]
        K = c.K.ravel()
        P = np.hstack([c.K, np.zeros((3, 1))]).ravel()
        return CameraInfo(
            header=header(self.store, t, T.CAMERA_OPTICAL),
            height=int(shape[0]),
            width=int(shape[1]),
            distortion_model="plumb_bob",
            d=np.zeros(5),
            k=K,
            r=np.eye(3).reshape(-1),
            p=P,
            binning_x=0,
            binning_y=0,
            roi=RegionOfInterest(x_offset=0, y_offset=0, height=0, width=0, do_rectify=False),
        )

    def joints(self, q: np.ndarray) -> None:
        """The echoed joints (rad) and the /tf tree they give (`RunTap` hands each instant's
        echo over once)."""
        t = self.now()
        JointState = self.store.types["sensor_msgs/msg/JointState"]
        msg = JointState(
            header=header(self.store, t, ""),
            name=list(self.params.joint_names),
            position=np.asarray(q, dtype=np.float64),
            velocity=np.zeros(0),
            effort=np.zeros(0),
        )
        self.out.write(T.JOINT_STATES, msg, t)
        self._tf(t, q)

    def command(self, q: np.ndarray, counts: np.ndarray) -> None:
        """A servo command: the angles it stands for (rad) and its PCA9685 counts."""
        t = self.now()
        JointCommand = self.store.types["pegbot_msgs/msg/JointCommand"]
        msg = JointCommand(
            header=header(self.store, t, ""),
            name=list(self.params.joint_names),
            position=np.asarray(q, dtype=np.float64),
            counts=np.rint(counts).astype(np.uint16),
        )
        self.out.write(T.JOINT_COMMANDS, msg, t)

    def base(self, v: float) -> None:
        """The car's commanded speed (m/s): odom -> base dead-reckoned from it."""
        t = self.now()
        self._x_odom += self._v * max(0.0, t - self._t_odom)
        self._v, self._t_odom = float(v), t

    def _tf(self, t: float, q) -> None:
        st = self.store
        TFMessage = st.types["tf2_msgs/msg/TFMessage"]
        x = self._x_odom + self._v * max(0.0, t - self._t_odom)
        X_OB = np.eye(4)
        X_OB[0, 3] = x
        links = [(T.ODOM, self.params.base_frame, X_OB)]
        links += joint_transforms(self._chain, self.params.joint_names, np.asarray(q, dtype=float))
        links.append((self.params.tool_frame, T.CAMERA_OPTICAL, np.asarray(self.params.camera.X_EC)))
        quats = quaternions(np.array([X[:3, :3] for _, _, X in links]))
        msg = TFMessage(
            transforms=[self._transform(t, a, b, X, r) for (a, b, X), r in zip(links, quats, strict=True)]
        )
        self.out.write(T.TF, msg, t)

    def _transform(self, t: float, parent: str, child: str, X: np.ndarray, quat: np.ndarray):
        st = self.store
        qx, qy, qz, qw = (float(v) for v in quat)
        return st.types["geometry_msgs/msg/TransformStamped"](
            header=header(st, t, parent),
            child_frame_id=child,
            transform=st.types["geometry_msgs/msg/Transform"](
                translation=st.types["geometry_msgs/msg/Vector3"](x=X[0, 3], y=X[1, 3], z=X[2, 3]),
                rotation=st.types["geometry_msgs/msg/Quaternion"](x=qx, y=qy, z=qz, w=qw),
            ),
        )

    def close(self) -> Path:
        return self.out.close()


QUEUE_ITEMS = 64  # calls waiting for a sink's thread at most (some 100 MB of frames)


class ThreadedSink:
    """A sink run on a thread of its own: each call is queued with the time it was made (on
    the station's clock) and made in order on that thread, so that the run's thread only
    hands over references (a frame's arrays are new each frame and never changed after).
    An error the sink meets is raised by `close()`."""

    METHODS = ("frame", "joints", "command", "base", "event", "serial", "sighting", "visual_sighting")

    def __init__(self, sink):
        import queue
        import threading

        self.sink = sink
        self._clock = None
        self._t = 0.0
        self.error: BaseException | None = None
        self._queue = queue.Queue(maxsize=QUEUE_ITEMS)
        self._thread = threading.Thread(target=self._run, name=f"{type(sink).__name__}", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            item = self._queue.get()
            if item is None:
                return
            name, args, t = item
            if self.error is not None:
                continue
            self._t = t
            try:
                if name == "set_clock":
                    self.sink.set_clock(lambda: self._t)
                else:
                    getattr(self.sink, name)(*args)
            except BaseException as e:  # kept for close()
                self.error = e

    def _call(self, name: str, *args) -> None:
        t = 0.0 if self._clock is None else float(self._clock())
        self._queue.put((name, args, t))

    def set_clock(self, clock) -> None:
        self._clock = clock
        self._call("set_clock")

    def __getattr__(self, name):
        if name in self.METHODS:
            return lambda *args: self._call(name, *args)
        return getattr(self.sink, name)

    def close(self):
        """Wait for the queued calls, then close the sink; returns what it closed."""
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
        if self.error is not None:
            from pegbot.exceptions import UsageError

            error, self.error = self.error, None
            raise UsageError(
                f"cannot write {getattr(self.sink, 'path', 'the recording')}: {error}"
            ) from error
        return self.sink.close()


class RunTap:
    """What a run does, handed to each of its sinks (a `RunRecorder`, a viewer): the
    station's frames, commands and echoes (`attach`), the run log's records, the serial
    lines and the mission's sightings (`listen`). Each sink has the methods `set_clock`,
    `frame`, `joints`, `command`, `base`, `event`, `serial`, `sighting` and `close`."""

    def __init__(self, params: RobotParams, sinks=(), threaded: bool = True, every_depth: bool = True):
        self.params = params
        self.sinks = [ThreadedSink(s) if threaded else s for s in sinks if s is not None]
        self.codec = ServoCodec.from_params(params)
        # False: a simulated frame's depth only where the mission read it (the simulator
        # renders depth on first read; a sweep's recordings then cost half as much)
        self.every_depth = every_depth
        self._pending = None
        self._clock = None
        self._last_joints_t = None

    def __bool__(self) -> bool:
        return bool(self.sinks)

    def attach(self, station) -> RecordingStation:
        """`station` wrapped so that what it does reaches the sinks, on its clock."""
        for s in self.sinks:
            s.set_clock(station.time)
        self._clock = station.time
        return RecordingStation(station, self)

    def listen(self, log=None, link=None, mission=None) -> None:
        """The run log's records (`RunLog`), the serial link's lines (`SerialLink`) and the
        mission's sightings (`Mission`) to the sinks, as they come."""
        if log is not None:
            log.listeners.append(self.event)
        if link is not None:
            link.log.listeners.append(self.serial)
        if mission is not None:
            mission.ctx.observer = self

    def _each(name):
        def fan(self, *args):
            for s in self.sinks:
                getattr(s, name)(*args)

        fan.__name__ = name
        return fan

    def frame(self, frame) -> None:
        """A frame read: to each sink with its depth in Z16 counts (None without depth),
        converted once; with `every_depth` False, held until the clock is to move on
        (`flush_frame`), by when the mission has read its depth or will not."""
        if frame is None:
            return
        if self.every_depth:
            self._send(frame, frame.depth_m)
            return
        if self._pending is not None and self._pending is not frame:
            self.flush_frame()
        self._pending = frame

    def flush_frame(self) -> None:
        """The frame held back, with its depth if the mission read it."""
        frame, self._pending = self._pending, None
        if frame is not None:
            # a simulated frame's depth if the mission read it (never rendered now: the clock
            # may have moved on); any other frame's as it came
            depth = frame.depth_if_read if hasattr(frame, "depth_if_read") else frame.depth_m
            self._send(frame, depth)

    def _send(self, frame, depth) -> None:
        counts = None if depth is None else z16_counts(depth, self.params.camera.depth_unit_m)
        for s in self.sinks:
            s.frame(frame, counts)

    def joints(self, q) -> None:
        """The echoed joints (rad) to each sink, once an instant of the station's clock (a
        frame read and a wait that ends at that instant echo the same joints)."""
        if self._clock is not None:
            t = float(self._clock())
            if t == self._last_joints_t:
                return
            self._last_joints_t = t
        q = np.array(q, dtype=float)  # a copy of its own: the sinks may use it later
        for s in self.sinks:
            s.joints(q)

    def command(self, counts) -> None:
        """A servo command's PCA9685 counts: to each sink with the angles they stand for
        (rad), decoded once."""
        counts = np.array(counts, dtype=float)  # a copy of its own: the sinks may use it later
        q = self.codec.decode(counts)
        for s in self.sinks:
            s.command(q, counts)

    base = _each("base")
    event = _each("event")
    serial = _each("serial")
    sighting = _each("sighting")
    visual_sighting = _each("visual_sighting")
    del _each

    def close(self) -> list:
        """Close every sink, whole even when a signal comes meanwhile; returns what each
        closed (a recording's path, a viewer's)."""
        from pegbot.interrupts import shielded

        with shielded():
            self.flush_frame()
            return [s.close() for s in self.sinks]

    @property
    def recorder(self) -> RunRecorder | None:
        inner = [getattr(s, "sink", s) for s in self.sinks]
        return next((s for s in inner if isinstance(s, RunRecorder)), None)


class RecordingStation(StationWrapper):
    """A station whose frames, commands and echoes go to the tap's sinks; every call passes
    through to `station` unchanged."""

    def __init__(self, station, tap: RunTap):
        super().__init__(station)
        self.recorder = tap
        tap.joints(station.servo_echo())

    def read_frame(self):
        frame = self._station.read_frame()
        if frame is not None:
            self.recorder.frame(frame)
            self.recorder.joints(self._station.servo_echo())
        return frame

    def command_servos(self, q) -> None:
        self._station.command_servos(q)
        if np.all(np.isfinite(np.asarray(q, dtype=float))):
            self.recorder.command(self._station.command_echo().raw)

    def command_counts(self, counts) -> None:
        self._station.command_counts(counts)
        self.recorder.command(self._station.command_echo().raw)

    def command_base(self, v: float) -> None:
        self._station.command_base(v)
        if math.isfinite(v):
            self.recorder.base(v)

    def wait(self, dt: float) -> None:
        self.recorder.flush_frame()  # before the clock moves on: a simulated depth is of its instant
        self._station.wait(dt)
        self.recorder.joints(self._station.servo_echo())

    def halt(self) -> None:
        self._station.halt()
        self.recorder.base(0.0)
