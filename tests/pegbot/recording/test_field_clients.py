"""A recording as the field's own tools read it: Foxglove's MCAP and ROS 2 decoders (Node.js,
tests/clients) see the rings drawn on the image, the log in a log view, the tf tree rooted
at odom with the car in it, stamps from the run's wall time; Rerun converts it."""

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

CLIENTS = Path(__file__).resolve().parents[2] / "clients"
CLIENT_TIMEOUT_S = 120


def require_clients():
    """Node.js and tests/clients' packages (`npm install --prefix tests/clients`): skipped
    without them, failed where PEGBOT_REQUIRE_CLIENTS is set, as in CI."""
    if shutil.which("node") is None or not (CLIENTS / "node_modules" / "@mcap" / "core").is_dir():
        if os.environ.get("PEGBOT_REQUIRE_CLIENTS"):
            pytest.fail("Node.js or tests/clients' packages are missing but PEGBOT_REQUIRE_CLIENTS is set")
        pytest.skip("needs Node.js and `npm install --prefix tests/clients`")


@pytest.fixture(scope="module")
def recorded(tmp_path_factory, params):
    from pegbot.models.scenario import Scenario
    from pegbot.runs.sim_run import run_sim_mission

    d = tmp_path_factory.mktemp("field")
    before_ns = time.time_ns()
    report = run_sim_mission(params, Scenario(), record=d / "run.mcap")
    assert report.success, report.reason
    return d / "run.mcap", before_ns, time.time_ns()


@pytest.fixture(scope="module")
def foxglove(recorded):
    require_clients()
    path, _, _ = recorded
    r = subprocess.run(
        ["node", str(CLIENTS / "foxglove_read.mjs"), str(path)],
        capture_output=True,
        text=True,
        timeout=CLIENT_TIMEOUT_S,
    )
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def ns_of(stamp: dict) -> int:
    return stamp["sec"] * 1_000_000_000 + stamp["nanosec"]


@pytest.mark.slow
def test_stamps_start_at_the_runs_wall_time(recorded, foxglove):
    _, before_ns, after_ns = recorded
    start = int(foxglove["metadata"]["pegbot"]["start_time_ns"])
    assert before_ns <= start <= after_ns
    assert int(foxglove["first_log_time_ns"]) == start
    topics = foxglove["topics"]
    assert ns_of(topics["/camera/color/image_raw"]["first"]["header"]["stamp"]) >= start
    assert topics["/clock"]["first"]["clock"] == {"sec": 0, "nanosec": 0}  # the station's time
    assert topics["/clock"]["count"] == topics["/joint_states"]["count"]


@pytest.mark.slow
def test_foxglove_sees_the_rings_the_log_and_the_tf_tree(foxglove, params):
    topics = foxglove["topics"]
    assert topics["/camera/color/image_annotations"]["schema"] == "foxglove_msgs/msg/ImageAnnotations"
    assert topics["/camera/color/image_annotations"]["count"] == topics["/pegbot/detections"]["count"] > 0
    first = topics["/camera/color/image_annotations"]["first"]
    assert first["circles"] and all(c["diameter"] > 0 for c in first["circles"])
    log = topics["/rosout"]
    assert log["schema"] == "rcl_interfaces/msg/Log" and log["count"] == topics["/pegbot/events"]["count"]
    assert log["first"]["level"] == 20 and log["first"]["msg"].startswith("scenario ")
    static = topics["/tf_static"]
    assert static["count"] == 1 and "durability: 1" in static["metadata"]["offered_qos_profiles"]
    edges = {t["child_frame_id"]: t["header"]["frame_id"] for t in static["first"]["transforms"]}
    edges.update({t["child_frame_id"]: t["header"]["frame_id"] for t in topics["/tf"]["first"]["transforms"]})
    frame, path = "camera_color_optical_frame", []
    while frame in edges:  # up the tree from the camera to its root
        path.append(frame)
        frame = edges[frame]
    assert frame == "odom" and path[-2:] == ["arm_base_link", "base_link"]
    assert params.tool_frame in path
    assert topics["/joint_commands"]["schema"] == "sensor_msgs/msg/JointState"
    assert topics["/pegbot/sightings"]["first"]["phase"] == "search"


@pytest.mark.slow
def test_rerun_converts_the_recording(recorded, tmp_path):
    pytest.importorskip("rerun")
    path, _, _ = recorded
    out = tmp_path / "run.rrd"
    env = {**os.environ, "RERUN_ANALYTICS": "0", "RUST_LOG": "error"}
    cmd = [sys.executable, "-m", "rerun"]
    r = subprocess.run(
        [*cmd, "mcap", "convert", str(path), "-o", str(out)], capture_output=True, text=True, env=env
    )
    assert r.returncode == 0 and out.stat().st_size > 0, r.stderr
    r = subprocess.run([*cmd, "rrd", "verify", str(out)], capture_output=True, text=True, env=env)
    assert r.returncode == 0, r.stderr
