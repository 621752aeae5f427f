"""A run's recording: read back with rosbags (not pegbot's reader), its topics, types,
stamps, frames, URDF, /tf against the DH kinematics, the commands' counts against the
servo codec; `pegbot log --jsonl` against --log; `replay` the same on a simulated run."""

import json
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import ros2_messages, run_pegbot

TOPICS = {
    "/camera/color/image_raw": "sensor_msgs/msg/Image",
    "/camera/aligned_depth_to_color/image_raw": "sensor_msgs/msg/Image",
    "/camera/color/camera_info": "sensor_msgs/msg/CameraInfo",
    "/joint_states": "sensor_msgs/msg/JointState",
    "/joint_commands": "sensor_msgs/msg/JointState",
    "/joint_commands/counts": "std_msgs/msg/UInt16MultiArray",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/clock": "rosgraph_msgs/msg/Clock",
    "/robot_description": "std_msgs/msg/String",
    "/rosout": "rcl_interfaces/msg/Log",
    "/camera/color/image_annotations": "foxglove_msgs/msg/ImageAnnotations",
    "/pegbot/detections": "std_msgs/msg/String",
    "/pegbot/sightings": "pegbot_msgs/msg/Sighting",
    "/pegbot/events": "std_msgs/msg/String",
}
FK_TOL_M = 1e-9  # /tf's URDF chain against the DH table's forward kinematics (m, and rotation)
DECODE_TOL_RAD = 1e-12


def read_all(path: Path):
    """Every message, decoded by rosbags from the file's own schemas."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out = {}
    with AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE)) as reader:
        types = {c.topic: c.msgtype for c in reader.connections}
        for c, ns, raw in reader.messages():
            out.setdefault(c.topic, []).append((ns, reader.deserialize(raw, c.msgtype)))
    return types, out


def _X(tf) -> np.ndarray:
    from scipy.spatial.transform import Rotation

    t, r = tf.transform.translation, tf.transform.rotation
    X = np.eye(4)
    X[:3, :3] = Rotation.from_quat([r.x, r.y, r.z, r.w]).as_matrix()
    X[:3, 3] = [t.x, t.y, t.z]
    return X


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, params):
    """A simulated mission recorded in this process, with the frames the station gave counted."""
    from pegbot.models.scenario import Scenario
    from pegbot.robot_io.sim.simulated import SimulatedStation
    from pegbot.runs.sim_run import run_sim_mission

    d = tmp_path_factory.mktemp("recorded")
    read = []
    original = SimulatedStation.read_frame

    def counted(self):
        f = original(self)
        read.append(f.t)
        return f

    SimulatedStation.read_frame = counted
    try:
        report = run_sim_mission(params, Scenario(), log_path=d / "run.jsonl", record=d / "run.mcap")
    finally:
        SimulatedStation.read_frame = original
    return d, report, sorted(set(read))


@pytest.mark.slow
def test_the_recording_holds_every_topic_on_one_clock(recorded, params, kin):
    d, report, frames_read = recorded
    assert report.success, report.reason
    types, msgs = read_all(d / "run.mcap")
    assert {t: types[t] for t in TOPICS} == TOPICS and types["/pegbot/params"] == "std_msgs/msg/String"
    for topic, items in msgs.items():
        stamps = [ns for ns, _ in items]
        assert all(b > a for a, b in zip(stamps, stamps[1:], strict=False)), topic
    # one colour frame (and its depth) per frame the mission read
    assert len(msgs["/camera/color/image_raw"]) == len(frames_read)
    assert len(msgs["/camera/aligned_depth_to_color/image_raw"]) == len(frames_read)
    img = msgs["/camera/color/image_raw"][0][1]
    depth = msgs["/camera/aligned_depth_to_color/image_raw"][0][1]
    assert (img.encoding, depth.encoding) == ("bgr8", "16UC1")
    info = msgs["/camera/color/camera_info"][0][1]
    cam = params.camera.intrinsics
    assert np.array_equal(np.asarray(info.k).reshape(3, 3), cam.K) and (info.width, info.height) == cam.size
    # the URDF, latched: the car as base_link (REP 105), the arm's joints on it
    urdf = ET.fromstring(msgs["/robot_description"][0][1].data)
    movable = [j.get("name") for j in urdf.iter("joint") if j.get("type") != "fixed"]
    assert tuple(movable) == params.joint_names
    links = {link.get("name") for link in urdf.iter("link")}
    assert {"base_link", "arm_base_link", params.tool_frame, "camera_color_optical_frame"} <= links
    assert len(msgs["/tf_static"]) == 1


@pytest.mark.slow
def test_an_independent_reader_finds_each_message_once_its_header_stamps_increasing(recorded):
    """mcap_ros2 (not rosbags, not pegbot's reader): per topic, header stamps strictly
    increase, and no echo of the joints is written twice."""
    d, _, _ = recorded
    stamps: dict[str, list[int]] = {}
    joints = []
    for topic, msg in ros2_messages(d / "run.mcap"):
        header = getattr(msg, "header", None)
        if header is not None:
            stamps.setdefault(topic, []).append(header.stamp.sec * 10**9 + header.stamp.nanosec)
        if topic == "/joint_states":
            joints.append((msg.header.stamp.sec, msg.header.stamp.nanosec))
    assert {"/joint_states", "/joint_commands", "/camera/color/image_raw"} <= set(stamps)
    for topic, ns in stamps.items():
        assert all(b > a for a, b in zip(ns, ns[1:], strict=False)), topic
    assert len(joints) == len(set(joints)) > 10


@pytest.mark.slow
def test_the_file_says_what_run_it_holds(recorded, params):
    """The MCAP metadata record "pegbot", read by the mcap library itself: the version, the
    robot and its parts, the scenario's seed and hole."""
    from mcap.reader import make_reader

    from pegbot import __version__

    d, _, _ = recorded
    with open(d / "run.mcap", "rb") as f:
        records = {m.name: m.metadata for m in make_reader(f).iter_metadata()}
    meta = records["pegbot"]
    assert meta["version"] == __version__ and meta["robot"] == params.name
    assert meta["parts"] == "actuators=mg996r-pca9685, base=tracks-l298n, camera=d435i"
    assert meta["seed"] == "0" and json.loads(meta["p_WH"]) == [0.8, -0.25, 0.15]
    assert meta["drake"] and meta["commit"]


@pytest.mark.slow
def test_tf_is_the_arm_by_fk_and_the_commands_carry_their_counts(recorded, params, kin):
    from pegbot.models.servo_codec import ServoCodec

    d, _, _ = recorded
    _, msgs = read_all(d / "run.mcap")
    states = msgs["/joint_states"]
    tfs = msgs["/tf"]
    static = {t.child_frame_id: (t.header.frame_id, _X(t)) for t in msgs["/tf_static"][0][1].transforms}
    assert len(states) == len(tfs)
    for (_, js), (_, tf) in list(zip(states, tfs, strict=True))[::25]:
        moving = {t.child_frame_id: (t.header.frame_id, _X(t)) for t in tf.transforms}
        assert not set(moving) & set(static)  # a fixed transform is on /tf_static alone
        by_child = {**static, **moving}
        X, frame = np.eye(4), params.tool_frame
        while frame != "arm_base_link":  # up the URDF's chain to the arm's base
            parent, X_PC = by_child[frame]
            X, frame = X_PC @ X, parent
        assert np.allclose(X, kin.fk(np.asarray(js.position)), atol=FK_TOL_M)
        assert by_child["camera_color_optical_frame"][0] == params.tool_frame
        parent, X_mount = by_child["arm_base_link"]
        assert parent == "base_link" and np.allclose(X_mount[:3, 3], params.p_CarB, atol=FK_TOL_M)
        assert by_child["base_link"][0] == "odom"
    codec = ServoCodec.from_params(params)
    commands, counts = msgs["/joint_commands"], msgs["/joint_commands/counts"]
    assert len(commands) == len(counts) > 0
    for (_, cmd), (_, sent) in zip(commands, counts, strict=True):
        assert tuple(cmd.name) == params.joint_names
        assert np.allclose(codec.decode(np.asarray(sent.data, float)), cmd.position, atol=DECODE_TOL_RAD)


@pytest.mark.slow
def test_log_exports_the_run_log_and_replay_is_the_same(recorded):
    d, _, _ = recorded
    r = run_pegbot("log", d / "run.mcap", "--jsonl")
    assert r.returncode == 0, r.stderr
    exported = [json.loads(x) for x in r.stdout.splitlines()]
    assert exported == [json.loads(x) for x in (d / "run.jsonl").read_text().splitlines()]
    r = run_pegbot("replay", d / "run.mcap", "--json", "--calibration", "none")
    assert r.returncode == 0, r.stdout + r.stderr
    data = json.loads(r.stdout)
    measured = [e for e in exported if e["event"] == "phase_end" and e["phase"] == "measure"][-1]
    assert data["same"] is True and data["mismatches"] == []
    assert data["hole_B_m"] == data["recorded_hole_B_m"] == measured["p_B"]
    _, msgs = read_all(d / "run.mcap")
    assert data["detections"] == len(msgs["/pegbot/detections"]) > 0
    assert data["frames"] == len(msgs["/camera/color/image_raw"])


@pytest.mark.slow
def test_replay_notices_a_detector_that_sees_otherwise(recorded, params, monkeypatch):
    from dataclasses import replace

    from pegbot.perception.target import TargetDetector
    from pegbot.recording import Recording
    from pegbot.runs.replay import replay

    d, _, _ = recorded
    detect = TargetDetector.detect

    def shifted(self, image, ignore=None):
        det = detect(self, image, ignore)
        if det.target is None:
            return det
        return replace(det, target=replace(det.target, uv=det.target.uv + 0.25))  # a quarter pixel

    monkeypatch.setattr(TargetDetector, "detect", shifted)
    with Recording(d / "run.mcap") as rec:
        result = replay(rec, params)
    assert not result.same and result.mismatches and "uv_px" in result.mismatches[0]["differs"]


@pytest.mark.slow
def test_replay_refuses_another_model(recorded, tmp_path):
    d, _, _ = recorded
    cal = tmp_path / "calibration.toml"
    cal.write_text("[camera]\nfx = 620.0\n")  # another focal length (px)
    r = run_pegbot("replay", d / "run.mcap", "--calibration", cal)
    assert r.returncode == 2 and "another model" in r.stderr and "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


@pytest.mark.slow
def test_calibrate_arm_records_its_views(tmp_path, params):
    rec = tmp_path / "calibration.mcap"
    r = run_pegbot(
        "calibrate",
        "arm",
        "--sim",
        "--views",
        "8",
        "--out",
        tmp_path / "c.toml",
        "--record",
        rec,
        timeout=600,
    )
    assert r.returncode == 0, r.stderr
    types, msgs = read_all(rec)
    assert {t: types[t] for t in TOPICS if t in types} == {t: TOPICS[t] for t in types if t in TOPICS}
    assert len(msgs["/camera/color/image_raw"]) >= 8  # every view it took, at least
    assert len(msgs["/joint_commands"]) > 0 and len(msgs["/pegbot/events"]) > 0


def test_a_sweeps_tap_never_renders_a_depth_the_mission_did_not_read(params):
    """Held until the clock moves on, a frame goes out with the depth the mission read, and
    without one it did not: reading it then would be another instant's (an error)."""
    from pegbot.recording.tap import RunTap
    from pegbot.robot_io.station import Frame

    class Sink:
        def __init__(self):
            self.frames = []

        def frame(self, frame, counts):
            self.frames.append((frame.t, None if counts is None else counts.copy()))

    def never():
        raise AssertionError("rendered a depth nobody read")

    sink = Sink()
    tap = RunTap(params, [sink], threaded=False, every_depth=False)
    color = np.zeros((4, 4, 3), np.uint8)
    unread = Frame(color, 0.0, render_depth=never, clock=lambda: 0.0)
    read = Frame(color, 0.1, render_depth=lambda: np.full((4, 4), 0.5), clock=lambda: 0.1)
    tap.frame(unread)
    tap.frame(read)  # the first goes out as the second comes
    _ = read.depth_m  # the mission reads this one's depth
    tap.flush_frame()
    assert [t for t, _ in sink.frames] == [0.0, 0.1]
    assert sink.frames[0][1] is None and np.all(sink.frames[1][1] == 500)


EULER_TOL_M = 1e-5  # a fine Euler integration's own error at 1e-5 s steps over 4 s


def test_a_holonomic_bases_odometry_integrates_its_twists(tmp_path):
    """odom -> base_link of LeKiwi's twists (sideways, turning) against a fine Euler
    integration of the same commands."""
    from pegbot.models.robot_folders import load_robot
    from pegbot.recording.tap import RunRecorder

    rec = RunRecorder(tmp_path / "r.mcap", load_robot("lekiwi"))
    now = [0.0]
    rec.set_clock(lambda: now[0])
    commands = [(0.0, (0.1, 0.0, 0.0)), (1.0, (0.0, -0.05, 0.0)), (2.5, (0.05, 0.02, 0.4)), (4.0, 0.0)]
    for t, v in commands:
        now[0] = t
        rec.base(v)
    pose, dt = np.zeros(3), 1e-5
    for (t0, v), (t1, _) in zip(commands, commands[1:], strict=False):
        vx, vy, wz = (v, 0.0, 0.0) if np.ndim(v) == 0 else v
        for _ in range(round((t1 - t0) / dt)):
            c, s = np.cos(pose[2]), np.sin(pose[2])
            pose += dt * np.array([c * vx - s * vy, s * vx + c * vy, wz])
    assert np.allclose(rec._odom_at(4.0), pose, atol=EULER_TOL_M)
    rec.out.close()
