"""Every bad input: one clear line on stderr, its documented exit status (2: usage or
input; 3: no plan exists), no traceback, no hang, and nothing left behind. The list keeps
the inputs a first build was found to mishandle (random bytes as each kind of file, a FIFO,
nesting, wrong suffixes, out-of-range numbers, outputs that cannot be written)."""

import json
import os
import re
import subprocess
import sys

import numpy as np
import pytest

from pegbot.models.params import DEFAULT_PARAMS_FILE

HANG_S = 60  # a command that reads a FIFO blocks forever; this is long enough for any other

ROBOT_TOML = (
    DEFAULT_PARAMS_FILE.read_text()
    .replace('urdf = "arm.urdf"', f'urdf = "{DEFAULT_PARAMS_FILE.parent / "arm.urdf"}"')
    .replace('urdf = "car.urdf"', f'urdf = "{DEFAULT_PARAMS_FILE.parent / "car.urdf"}"')
)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("bad")
    rng = np.random.default_rng(0)
    (d / "random.bin").write_bytes(rng.integers(0, 256, 2000, dtype=np.uint8).tobytes())
    (d / "png.bin").write_bytes(b"\x89PNG\r\n\x1a\n" + rng.integers(0, 256, 500, dtype=np.uint8).tobytes())
    (d / "bad.png").write_bytes((d / "png.bin").read_bytes())
    (d / "random.mcap").write_bytes((d / "random.bin").read_bytes())
    (d / "deep.json").write_text("[" * 100_000 + "]" * 100_000)
    (d / "deep.toml").write_text("a = " + "[" * 100_000 + "]" * 100_000 + "\n")
    (d / "empty.toml").write_text("")
    os.mkfifo(d / "fifo")
    (d / "dir").mkdir()
    mm = ROBOT_TOML.replace("a = [0.0, 0.1004, 0.170, 0.095]", "a = [0.0, 100.4, 170.0, 95.0]")
    (d / "robot_mm.toml").write_text(mm.replace("d = [0.023, 0.0, 0.0, 0.0]", "d = [23.0, 0.0, 0.0, 0.0]"))
    (d / "robot_car_mm.toml").write_text(
        ROBOT_TOML.replace("p_CarB = [0.0, 0.0, 0.10]", "p_CarB = [0, 0, 100]")
    )
    import cv2

    cv2.imwrite(str(d / "one.png"), np.zeros((1, 1, 3), np.uint8))
    (d / "huge.png").write_bytes(png_claiming(100_000, 100_000))
    (d / "corrupt.toml").write_text("[calibration\nsource = \n")
    (d / "oddparts.toml").write_text(ROBOT_TOML.replace('base = "tracks-l298n"', 'base = "hovercraft"'))
    (d / "steps0.toml").write_text(ROBOT_TOML.replace("steps = 4096", "steps = 0"))
    (d / "scenario_mm.toml").write_text("[target]\nx = 800.0\nlateral = 250.0\nheight = 150.0\n")
    for name, mesh in (("pkgmesh", "package://nowhere/part.stl"), ("nomesh", "meshes/part.stl")):
        arm = d / name
        arm.mkdir()
        urdf = (DEFAULT_PARAMS_FILE.parent / "arm.urdf").read_text()
        (arm / "arm.urdf").write_text(
            urdf.replace('<box size="0.05 0.03 0.016"/>', f'<mesh filename="{mesh}"/>', 1)
        )
        (arm / "car.urdf").write_text((DEFAULT_PARAMS_FILE.parent / "car.urdf").read_text())
        (arm / "robot.toml").write_text(DEFAULT_PARAMS_FILE.read_text())
    (d / "dir.mcap").mkdir()
    os.mkfifo(d / "fifo.mcap")
    from pegbot.recording.writer import McapRecorder

    rec = McapRecorder(d / "events.mcap")  # a run's log and no serial line, as a simulated run's
    rec.write_json("/pegbot/events", {"event": "mission_start", "t": 0.0}, 0.0)
    rec.close()
    (d / "out").mkdir()
    return d


def png_claiming(width: int, height: int) -> bytes:
    """A PNG of a few bytes whose header claims width x height px."""
    import struct
    import zlib

    def chunk(kind: bytes, data: bytes) -> bytes:
        return struct.pack(">I", len(data)) + kind + data + struct.pack(">I", zlib.crc32(kind + data))

    ihdr = struct.pack(">IIBBBBB", width, height, 8, 2, 0, 0, 0)
    return (
        b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", ihdr) + chunk(b"IDAT", zlib.compress(b"")) + chunk(b"IEND", b"")
    )


HOLE = ("--hole", "0", "-0.25", "0.05")
# (arguments, exit status, a word the line must hold); {d} is the folder of bad files
CASES = [
    (("robots", "--robot", "nope"), 2, "no packaged robot named 'nope'"),
    (("model", "--robot", "tracked4r", "--params", "{d}/robot_mm.toml"), 2, "give one of them"),
    (("model", "--params", "{d}/oddparts.toml"), 2, "no base kind named 'hovercraft'"),
    (("model", "--params", "{d}/random.bin"), 2, "not UTF-8"),
    (("model", "--calibration", "{d}/random.bin"), 2, "not UTF-8"),
    (("model", "--params", "{d}/deep.toml"), 2, "nested too deep"),
    (("model", "--params", "{d}/fifo"), 2, "not a regular file"),
    (("model", "--params", "{d}/dir"), 2, "Is a directory"),
    (("model", "--params", "{d}/empty.toml"), 2, "missing"),
    (("model", "--params", "{d}/robot_mm.toml"), 2, "metres"),
    (("model", "--params", "{d}/robot_car_mm.toml"), 2, "metres"),
    (("model", "--calibration", "{d}/fifo"), 2, "not a regular file"),
    (("model", "--urdf", "{d}/out/arm.txt"), 2, ".urdf"),
    (("sim", "--html", "{d}/out/p.png"), 2, ".html"),
    (("sim", "--scenario", "{d}/random.bin"), 2, "not UTF-8"),
    (("sim", "--scenario", "{d}/fifo"), 2, "not a regular file"),
    (("sim", "--scenario", "{d}/deep.toml"), 2, "nested too deep"),
    (("execute", "{d}/png.bin", "--dry-run"), 2, "not UTF-8"),
    (("execute", "{d}/deep.json", "--dry-run"), 2, "nested too deep"),
    (("execute", "{d}/fifo", "--dry-run"), 2, "not a regular file"),
    (("execute", "{d}/dir", "--dry-run"), 2, "Is a directory"),
    (("execute", "{d}/empty.toml", "--dry-run"), 2, "not JSON"),
    (("plan", *HOLE, "--plot", "{d}/out/x.txt", "--out", "{d}/out/plan.json"), 2, ".png"),
    (("plan", *HOLE, "--out", "{d}/out/plan.txt"), 2, ".json"),
    (("plan", *HOLE, "--out", "{d}/dir"), 2, "folder"),
    (("plan", *HOLE, "--html", "{d}/out/p.png"), 2, ".html"),
    (("plan", "--hole", "0", "-0.25", "150"), 2, "metres"),
    (("plan", "--hole", "0", "-0.25", "1e300"), 2, "metres"),
    (("plan", "--hole", "0", "-0.25", "nan"), 2, "finite"),
    (("model", "new", "--out", "{d}/out/arm", "--a", "0.1", "-0.1", "0.1"), 2, "--a A3: -0.1 m"),
    (
        ("model", "new", "--out", "{d}/out/arm", "--a", "0.1", "0.1", "0.1", "--link-mass", "0", "1", "1"),
        2,
        "--link-mass M2",
    ),
    (("fk", "1e300", "0", "0", "0"), 2, "degrees"),
    (("fk", "90", "0", "0", "0"), 2, "degrees"),
    (("ik", "0", "0", "250"), 2, "metres"),
    (("detect", "{d}/one.png"), 2, "too small"),
    (("detect", "{d}/random.bin"), 2, "not a readable"),
    (("detect", "{d}/bad.png"), 2, "not a readable"),
    (("detect", "{d}/fifo"), 2, "not a regular file"),
    (("detect", "{d}/one.png", "--annotate", "{d}/out/a.txt"), 2, ".png"),
    (("calibrate", "board", "--out", "{d}/out/b.txt"), 2, ".pdf"),
    (("calibrate", "board", "--out", "{d}/out/charuco"), 2, ".pdf"),
    (("calibrate", "gauge", "--out", "{d}/out/g.png"), 2, ".pdf"),
    (("calibrate", "arm", "--sim", "--out", "{d}/dir"), 2, "folder"),
    (("calibrate", "arm", "--sim", "--serial-log", "{d}/dir"), 2, "folder"),
    (("ping", "--port", "/dev/null", "--timeout", "-1"), 2, "(0, 10] s"),
    (("ping", "--port", "/dev/null", "--timeout", "0"), 2, "(0, 10] s"),
    (("ping", "--port", "/dev/null", "--serial-log", "{d}/dir"), 2, "folder"),
    (("sim", "--log", "{d}/dir"), 2, "folder"),
    (("sim", "--firmware", "--serial-log", "{d}/random.bin/x.jsonl"), 2, "not a folder"),
    (("demo", "--out", "{d}/random.bin"), 2, "is a file"),
    (("render", "--out", "{d}/random.bin"), 2, "is a file"),
    (("eval", "--joint-offset-max", "7", "--episodes", "1"), 2, "rad"),
    (("eval", "--camera-offset-max", "3", "--episodes", "1"), 2, "m"),
    (("eval", "--fault-rate", "0.001", "--episodes", "1"), 2, "needs --firmware"),
    (("eval", "--firmware", "--fault-rate", "0.7", "--episodes", "1"), 2, "per byte"),
    (("eval", "--episodes", "1", "--out", "{d}/random.bin"), 2, "is a file"),
    (("design", "--a2", "0.1", "0.12", "--a3", "0.15", "0.17", "--params", "{d}/random.bin"), 2, "not UTF-8"),
    (("design", "--a2", "0.1", "0.12", "--a3", "0.15", "0.17", "--out", "{d}/random.bin"), 2, "is a file"),
    (("model", "new", "--out", "{d}/random.bin", "--a", "0.12", "0.15", "0.09"), 2, "is a file"),
    (
        ("model", "new", "--out", "{d}/out/arm", "--a", "0.12", "0.15", "0.09", "--params", "{d}/fifo"),
        2,
        "regular",
    ),
    (("run", "--port", "/dev/null", "--search-timeout", "-1"), 2, "s"),
    (("run", "--port", "/dev/null", "--log", "{d}/dir"), 2, "folder"),
    (("park", "--port", "/dev/null", "--hold", "-5"), 2, "s"),
    (("jog", "--sim", "--port", "/dev/null", "--joint", "elbow", "--to", "-1"), 2, "not both"),
    (("jog", "--sim", "--joint", "elbow", "--channel", "2", "--to", "1"), 2, "not allowed"),
    (("jog", "--sim", "--joint", "wrist", "--to", "90"), 2, "--degrees"),
    (("jog", "--sim", "--channel", "3", "--us", "1.5"), 2, "microseconds"),
    (("drive", "--port", "/dev/null", "--duty", "10"), 2, "dead zone"),
    (("flash", "--port", "COM:3", "--dry-run"), 2, "':'"),
    (("calibrate", "target", "--out", "{d}/out/t.png"), 2, ".pdf"),
    (("sim", "--record", "{d}/out/run.bag"), 2, ".mcap"),
    (("sim", "--record", "{d}/dir"), 2, "folder"),
    (("sim", "--viz", "--viz-save", "{d}/out/run.rrd"), 2, "give one"),
    (("sim", "--viz-save", "{d}/out/run.mcap"), 2, ".rrd"),
    (("run", "--port", "/dev/null", "--record", "{d}/random.bin/r.mcap"), 2, "not a folder"),
    (("run", "--port", "/dev/null", "--camera", "{d}/none.mcap"), 2, "no such file"),
    (("calibrate", "arm", "--sim", "--record", "{d}/out/c.txt"), 2, ".mcap"),
    (("log", "{d}/none.mcap"), 2, "no such file"),
    (("log", "{d}/random.bin"), 2, ".mcap"),
    (("log", "{d}/random.mcap", "--jsonl"), 2, "not an MCAP"),
    (("log", "{d}/random.mcap", "--jsonl", "--serial"), 2, "not allowed"),
    (("replay", "{d}/one.png"), 2, ".mcap"),
    (("replay", "{d}/random.mcap"), 2, "not an MCAP"),
    (("eval", "--resume", "{d}/dir"), 2, "episodes.jsonl"),
    (("eval", "--resume", "{d}/dir", "--out", "{d}/out"), 2, "drop --out"),
    # issue 40: outputs that cannot be made, refused before the work
    (("model", "new", "--out", "/proc/pegbot-arm", "--a", "0.12", "0.15", "0.09"), 2, "no file can be made"),
    (("sim", "--record", "/proc/x.mcap"), 2, "no file can be made"),
    (("sim", "--log", "/proc/x.jsonl"), 2, "no file can be made"),
    (("sim", "--viz-save", "/proc/x.rrd"), 2, "no file can be made"),
    (("sim", "--html", "/proc/p.html"), 2, "no file can be made"),
    (("run", "--port", "/dev/null", "--record", "/proc/x.mcap"), 2, "no file can be made"),
    (("design", "--a2", "0.1", "0.12", "--a3", "0.15", "0.17", "--out", "/proc/x"), 2, "no file can be made"),
    (("plan", *HOLE, "--out", "/dev/null"), 2, "not a regular file"),
    (("plan", *HOLE, "--out", "{d}/fifo"), 2, "not a regular file"),
    (("sim", "--log", "{d}/fifo"), 2, "not a regular file"),
    # refused before the views are taken: no recording of them is left
    (
        ("calibrate", "arm", "--sim", "--out", "{d}/corrupt.toml", "--record", "{d}/out/c.mcap"),
        2,
        "not valid TOML",
    ),
    # a builder's own files, checked as Drake loads them
    (("model", "--params", "{d}/pkgmesh/robot.toml"), 2, "package://"),
    (("plan", *HOLE, "--params", "{d}/pkgmesh/robot.toml"), 2, "package://"),
    (("sim", "--params", "{d}/pkgmesh/robot.toml"), 2, "package://"),
    (("model", "--params", "{d}/nomesh/robot.toml"), 2, "no such file"),
    (("plan", *HOLE, "--params", "{d}/nomesh/robot.toml"), 2, "no such file"),
    (
        (
            "model",
            "new",
            "--out",
            "{d}/out/arm",
            "--a",
            "0.12",
            "0.15",
            "0.09",
            "--link-mass",
            "1e308",
            "1e308",
            "1e308",
        ),
        2,
        "kg",
    ),
    (("model", "new", "--out", "{d}/out/arm", "--a", "1", "1", "1"), 2, "--a and --d1 are in metres"),
    (("flash", "--port", "/dev/ttyACM0", "--dry-run", "--params", "{d}/steps0.toml"), 2, "pca9685.steps"),
    # bad data files
    (("detect", "{d}/huge.png"), 2, "claims 100000x100000 px"),
    (("log", "{d}/events.mcap", "--serial"), 2, "holds no serial lines"),
    (("log", "{d}/dir.mcap"), 2, "a folder"),
    (("log", "{d}/fifo.mcap"), 2, "not a regular file"),
    # exit statuses and units as documented
    (("calibrate", "arm", "--sim", "--views", "100000"), 2, "8 to 100"),
    (("plan", *HOLE, "--depth", "20"), 2, "metres?"),
    (("plan", *HOLE, "--standoff", "40"), 2, "metres?"),
    (("sim", "--scenario", "{d}/scenario_mm.toml"), 2, "metres"),
]


def pegbot(*args):
    return subprocess.run(
        [sys.executable, "-m", "pegbot", *args], capture_output=True, text=True, timeout=HANG_S
    )


@pytest.mark.parametrize(("args", "status", "word"), CASES, ids=[" ".join(c[0])[:60] for c in CASES])
def test_a_bad_input_is_one_clear_line(files, args, status, word):
    for f in (files / "out").iterdir():
        f.unlink()
    r = pegbot(*(a.format(d=files) for a in args))
    lines = [x for x in r.stderr.strip().splitlines() if not x.startswith("INFO:drake:")]
    assert r.returncode == status, r.stderr
    assert len(lines) == 1 and "Traceback" not in r.stderr, r.stderr
    assert word in lines[0], lines[0]
    assert not list((files / "out").iterdir())  # nothing left behind


def test_json_piped_into_a_reader_that_stops_ends_quietly():
    p = subprocess.Popen(
        [sys.executable, "-m", "pegbot", "ik", "0.2", "-0.1", "0.1", "--json"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
    )
    p.stdout.close()  # the reader is gone before the command writes
    err = p.stderr.read().decode()
    assert p.wait(timeout=HANG_S) == 141 and err == ""


def test_the_list_covers_every_command():
    from pegbot.cli import build_parser

    sub = next(a for a in build_parser()._actions if a.dest == "command")
    covered = {c[0][0] for c in CASES}
    untested = set(sub.choices) - covered - {"emulate"}  # emulate reads no file a user names
    assert not untested, untested
    assert all(json.dumps(c[0]) for c in CASES)


def test_an_unknown_renderer_is_a_usage_error():
    r = subprocess.run(
        [sys.executable, "-m", "pegbot", "render", "--out", "out/never"],
        capture_output=True,
        text=True,
        timeout=HANG_S,
        env=os.environ | {"PEGBOT_RENDERER": "bogus"},
    )
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "PEGBOT_RENDERER='bogus'" in r.stderr, r.stderr


def test_calibrate_camera_without_a_realsense_is_a_device_error():
    pytest.importorskip("pyrealsense2")
    r = subprocess.run(
        [sys.executable, "-m", "pegbot", "calibrate", "camera", "--out", "never.toml"],
        capture_output=True,
        text=True,
        timeout=HANG_S,
    )
    assert r.returncode == 4 and "RealSense" in r.stderr and "Traceback" not in r.stderr, r.stderr
    assert not os.path.exists("never.toml")


def test_avrdude_says_why_it_failed_not_its_sign_off():
    from pegbot.commands.flash import avrdude_reason

    output = (
        "avrdude OS error: cannot set attributes for port /dev/null: Inappropriate ioctl for device\n"
        "avrdude error: unable to open programmer arduino on port /dev/null\n\navrdude done.  Thank you.\n"
    )
    assert avrdude_reason(output).startswith("avrdude OS error: cannot set attributes")
    assert avrdude_reason("avrdude done.  Thank you.\n") == "no output"


def test_a_hole_out_of_reach_is_said_in_one_unit():
    """The answer (stdout, exit 3) in m beyond a metre, with what to do, no unit note."""
    r = pegbot("plan", "--hole", "5", "0", "0")
    assert r.returncode == 3, r.stderr
    assert "m beyond the arm's reach; move the hole or the car" in r.stdout and "excess in" not in r.stdout
    assert re.search(r" 4\.\d\d m beyond", r.stdout), r.stdout
