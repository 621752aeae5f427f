"""Recording a run: `RunRecorder` turns what the mission sees and does into the
recording's messages (topics.py); `RunTap` hands it to each sink (the recorder, the
viewer), each on a thread of its own (`ThreadedSink`); `RecordingStation` passes every
station call through to the station it wraps and tells the tap of the frames read, the
commands sent and the echoed joints, on the station's clock (s)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pegbot.models import RobotParams
from pegbot.models.depth import z16_counts
from pegbot.models.servo_codec import ServoCodec
from pegbot.recording import topics as T
from pegbot.recording.description import ArmTree, describe
from pegbot.recording.writer import McapRecorder, header, image_msg, stamp_ns, time_msg
from pegbot.robot_io.station import StationWrapper, arm_angles
from pegbot.runlog import log_line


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


def run_metadata(params: RobotParams) -> dict:
    """What a recording says of the run in its MCAP metadata record "pegbot": the pegbot
    version and commit (when run from a checkout), the Python and Drake, the robot and its
    files, and the command line."""
    import sys

    from pegbot.provenance import provenance

    made = provenance()
    return {
        "version": made["pegbot"],
        "commit": made["commit"],
        "python": made["python"],
        "drake": made["drake"],
        "robot": params.name,
        "robot_toml": params.file,
        "calibration": params.calibration_file or "none",
        "parts": ", ".join(f"{role}={kind}" for role, kind in params.parts.items()),
        "command": " ".join(["pegbot", *sys.argv[1:]])
        if sys.argv and "pegbot" in sys.argv[0]
        else " ".join(sys.argv),
    }


RINGS_RGBA = (0.1, 0.9, 0.2, 1.0)  # the target's rings on the image
CIRCLE_RGBA = (1.0, 0.7, 0.1, 0.8)  # every other circle the detector found


class RunRecorder:
    """What a run records, into the MCAP file at `path`: the URDF of the base and the arm,
    the fixed transforms and the model (latched), then every frame, command, echo,
    sighting, run-log record and serial line as they come, stamped on the wall clock from
    the run's start plus the station's clock (`attach`; before a station exists, at 0)."""

    def __init__(self, path: Path | str, params: RobotParams):
        self.params = params
        self.out = McapRecorder(path)
        self.store = self.out.store
        self._arm_tree = ArmTree(params)
        self._clock = None
        self._last_frame_t = None
        self._odom = np.zeros(3)  # x, y (m), heading (rad) of base_link in odom, at _t_odom
        self._v, self._t_odom = np.zeros(3), 0.0
        self.frames = 0
        self.out.set_metadata("pegbot", **run_metadata(params))
        String = self.store.types["std_msgs/msg/String"]
        description = describe(params)
        self.out.write(T.ROBOT_DESCRIPTION, String(data=description.urdf), 0.0)
        self.out.write_json(T.PARAMS, model_record(params), 0.0)
        self._write_tf(T.TF_STATIC, 0.0, description.static)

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
        t = self.now()
        self.out.write_json(T.EVENTS, rec, t)
        level, line = log_line(rec)
        Log = self.store.types["rcl_interfaces/msg/Log"]
        self.out.write(
            T.ROSOUT,
            Log(
                stamp=time_msg(self.store, self.out.stamp(t)),
                level=level,
                name="pegbot",
                msg=line,
                file="",
                function=str(rec.get("event")),
                line=0,
            ),
            t,
        )

    def serial(self, rec: dict) -> None:
        self.out.write_json(T.SERIAL, rec, self.now())

    def sighting(self, frame, det, m, phase: str | None, phase_index: int = -1) -> None:
        """One sighted frame (the mission's sight listener)."""
        rec = self.sighting_record(frame, det, m, phase, phase_index)
        self.out.write_json(T.DETECTIONS, rec, frame.t)
        self._overlay(frame.t, det, rec)

    def visual_sighting(self, frame, det, hole, phase_index: int = -1) -> None:
        """One frame of the visual approach: the rings found (px) and the hole in C (m)."""
        rec = self.visual_record(frame, det, hole, phase_index)
        self.out.write_json(T.DETECTIONS, rec, frame.t)
        self._overlay(frame.t, det, rec)

    def _overlay(self, t: float, det, rec: dict) -> None:
        """A sighting drawn on its image (foxglove_msgs/ImageAnnotations, stamped as the
        image: the circles found, the target's rings, its phase and confidence) and its
        figures as numbers (pegbot_msgs/Sighting: px, m; NaN where none)."""
        st, ns = self.store, self.out.stamp(t)
        Point2, Color = st.types["foxglove_msgs/msg/Point2"], st.types["foxglove_msgs/msg/Color"]
        clear = Color(r=0.0, g=0.0, b=0.0, a=0.0)

        def circle(u, v, r, rgba, width):
            return st.types["foxglove_msgs/msg/CircleAnnotation"](
                timestamp=time_msg(st, ns),
                position=Point2(x=float(u), y=float(v)),
                diameter=2.0 * float(r),
                thickness=width,
                fill_color=clear,
                outline_color=Color(r=rgba[0], g=rgba[1], b=rgba[2], a=rgba[3]),
            )

        circles = [circle(u, v, r, CIRCLE_RGBA, 1.0) for u, v, r in rec["circles_px"]]
        texts = []
        if rec["uv_px"] is not None:
            u, v = rec["uv_px"]
            circles += [circle(u, v, r, RINGS_RGBA, 2.0) for r in rec["radii_px"]]
            texts.append(
                st.types["foxglove_msgs/msg/TextAnnotation"](
                    timestamp=time_msg(st, ns),
                    position=Point2(x=float(u) + max(rec["radii_px"]) + 4.0, y=float(v)),
                    text=f"{rec['phase']} {rec['confidence']:.2f}",
                    font_size=14.0,
                    text_color=Color(r=RINGS_RGBA[0], g=RINGS_RGBA[1], b=RINGS_RGBA[2], a=1.0),
                    background_color=Color(r=0.0, g=0.0, b=0.0, a=0.5),
                )
            )
        self.out.write(
            T.ANNOTATIONS,
            st.types["foxglove_msgs/msg/ImageAnnotations"](circles=circles, points=[], texts=texts),
            t,
        )
        Point = st.types["geometry_msgs/msg/Point"]
        nan = float("nan")

        def point(p):
            return (
                Point(x=nan, y=nan, z=nan)
                if p is None
                else Point(x=float(p[0]), y=float(p[1]), z=float(p[2]))
            )

        uv = (nan, nan) if rec["uv_px"] is None else rec["uv_px"]
        msg = st.types["pegbot_msgs/msg/Sighting"](
            header=header(st, ns, T.CAMERA_OPTICAL),
            phase=str(rec["phase"]),
            found=bool(rec["found"]),
            confidence=nan if rec["confidence"] is None else float(rec["confidence"]),
            target_u_px=float(uv[0]),
            target_v_px=float(uv[1]),
            radii_px=np.asarray([] if rec["radii_px"] is None else rec["radii_px"], dtype=np.float64),
            hole_b=point(rec.get("p_B_m")),
            hole_c=point(rec.get("p_C_m")),
            offset_m=nan if rec.get("offset_m") is None else float(rec["offset_m"]),
        )
        self.out.write(T.SIGHTINGS, msg, t)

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
        ns = self.out.stamp(t)
        self.out.write(T.COLOR, image_msg(st, frame.color, "bgr8", ns, T.CAMERA_OPTICAL), t)
        if depth_counts is not None:
            self.out.write(T.DEPTH, image_msg(st, depth_counts, "16UC1", ns, T.CAMERA_OPTICAL), t)
        self.out.write(T.CAMERA_INFO, self._camera_info(t, frame.color.shape), t)
        self.frames += 1

    def _camera_info(self, t: float, shape):
        c = self.params.camera.intrinsics
        CameraInfo = self.store.types["sensor_msgs/msg/CameraInfo"]
        RegionOfInterest = self.store.types["sensor_msgs/msg/RegionOfInterest"]
        K = c.K.ravel()
        P = np.hstack([c.K, np.zeros((3, 1))]).ravel()
        return CameraInfo(
            header=header(self.store, self.out.stamp(t), T.CAMERA_OPTICAL),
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
        """The echoed joints (rad), the /tf tree they give and the station's time on /clock
        (`RunTap` hands each instant's echo over once)."""
        t = self.now()
        JointState = self.store.types["sensor_msgs/msg/JointState"]
        ns = stamp_ns(t)
        self.out.write(
            T.CLOCK, self.store.types["rosgraph_msgs/msg/Clock"](clock=time_msg(self.store, ns)), t
        )
        msg = JointState(
            header=header(self.store, self.out.stamp(t), ""),
            name=list(self.params.joint_names),
            position=np.asarray(q, dtype=np.float64),
            velocity=np.zeros(0),
            effort=np.zeros(0),
        )
        self.out.write(T.JOINT_STATES, msg, t)
        self._tf(t, q)

    def command(self, q: np.ndarray, counts: np.ndarray) -> None:
        """A servo command: the angles it stands for (rad, /joint_commands) and its counts
        in the actuators' own units (/joint_commands/counts, the joints in order)."""
        t = self.now()
        st = self.store
        msg = st.types["sensor_msgs/msg/JointState"](
            header=header(st, self.out.stamp(t), ""),
            name=list(self.params.joint_names),
            position=np.asarray(q, dtype=np.float64),
            velocity=np.zeros(0),
            effort=np.zeros(0),
        )
        self.out.write(T.JOINT_COMMANDS, msg, t)
        Layout, Dim = st.types["std_msgs/msg/MultiArrayLayout"], st.types["std_msgs/msg/MultiArrayDimension"]
        n = len(self.params.joint_names)
        counts_msg = st.types["std_msgs/msg/UInt16MultiArray"](
            layout=Layout(dim=[Dim(label="joints", size=n, stride=n)], data_offset=0),
            data=np.rint(counts).astype(np.uint16),
        )
        self.out.write(T.JOINT_COMMAND_COUNTS, counts_msg, t)

    def base(self, v) -> None:
        """The base's command: a speed along its path (m/s) or a twist (vx, vy m/s in the
        base's frame, wz rad/s); odom -> base dead-reckoned from it."""
        t = self.now()
        self._odom = self._odom_at(t)
        twist = np.zeros(3)
        given = np.atleast_1d(np.asarray(v, dtype=float))[:3]
        twist[: given.size] = given
        self._v, self._t_odom = twist, t

    def _odom_at(self, t: float) -> np.ndarray:
        """x, y (m) and heading (rad) at t (s): the twist held since the last command (an
        arc when it turns: SE(2)'s exponential)."""
        dt = max(0.0, t - self._t_odom)
        x, y, heading = self._odom
        vx, vy, wz = self._v
        if wz == 0.0:
            dx, dy = vx * dt, vy * dt
        else:
            a = wz * dt
            sa, ca = math.sin(a) / wz, (1.0 - math.cos(a)) / wz
            dx, dy = sa * vx - ca * vy, ca * vx + sa * vy
        c, s = math.cos(heading), math.sin(heading)
        return np.array([x + (c * dx - s * dy), y + (s * dx + c * dy), heading + wz * dt])

    def _tf(self, t: float, q) -> None:
        """odom -> base_link (the car's commanded speed integrated) and the arm's moving
        joints at q (rad) on /tf."""
        x, y, heading = self._odom_at(t)
        c, s = math.cos(heading), math.sin(heading)
        X_OB = np.array([[c, -s, 0.0, x], [s, c, 0.0, y], [0.0, 0.0, 1.0, 0.0], [0.0, 0.0, 0.0, 1.0]])
        links = [(T.ODOM, T.BASE_LINK, X_OB), *self._arm_tree.moving(np.asarray(q, dtype=float))]
        self._write_tf(T.TF, t, links)

    def _write_tf(self, topic: str, t: float, links: list) -> None:
        quats = quaternions(np.array([X[:3, :3] for _, _, X in links]))
        ns = self.out.stamp(t)
        msg = self.store.types["tf2_msgs/msg/TFMessage"](
            transforms=[self._transform(ns, a, b, X, r) for (a, b, X), r in zip(links, quats, strict=True)]
        )
        self.out.write(topic, msg, t)

    def _transform(self, ns: int, parent: str, child: str, X: np.ndarray, quat: np.ndarray):
        st = self.store
        qx, qy, qz, qw = (float(v) for v in quat)
        return st.types["geometry_msgs/msg/TransformStamped"](
            header=header(st, ns, parent),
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
        from pegbot.interrupts import shielded

        t = 0.0 if self._clock is None else float(self._clock())
        with shielded():  # the queue's lock is never left held by a signal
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
        tap.joints(arm_angles(station))

    def read_frame(self):
        frame = self._station.read_frame()
        if frame is not None:
            self.recorder.frame(frame)
            self.recorder.joints(arm_angles(self._station))
        return frame

    def command_servos(self, q) -> None:
        self._station.command_servos(q)
        if np.all(np.isfinite(np.asarray(q, dtype=float))):
            self.recorder.command(self._station.command_echo().raw)

    def command_counts(self, counts) -> None:
        self._station.command_counts(counts)
        self.recorder.command(self._station.command_echo().raw)

    def command_base(self, v) -> None:
        self._station.command_base(v)
        if np.all(np.isfinite(np.asarray(v, dtype=float))):
            self.recorder.base(v)

    def wait(self, dt: float) -> None:
        self.recorder.flush_frame()  # before the clock moves on: a simulated depth is of its instant
        self._station.wait(dt)
        self.recorder.joints(arm_angles(self._station))

    def halt(self) -> None:
        self._station.halt()
        self.recorder.base(0.0)
