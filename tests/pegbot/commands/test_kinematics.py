"""The `pegbot fk | ik | model` commands through a subprocess."""

import json
import re
import subprocess
import sys

import numpy as np
import pytest


def run(*args):
    return subprocess.run(
        [sys.executable, "-m", "pegbot", *args], capture_output=True, text=True, timeout=120
    )


def test_fk_json(kin):
    r = run("fk", "-1.2", "1.0", "-1.5", "0.3", "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    q = np.array([-1.2, 1.0, -1.5, 0.3])
    np.testing.assert_allclose(data["p_BE"], kin.fk(q)[:3, 3], atol=1e-12)
    np.testing.assert_allclose(data["X_BE"], kin.fk(q), atol=1e-12)
    assert data["phi"] == pytest.approx(-0.2)


def test_fk_degrees(kin):
    r = run("fk", "-90", "90", "-90", "0", "--degrees", "--json")
    data = json.loads(r.stdout)
    np.testing.assert_allclose(data["p_BE"], kin.fk(np.radians([-90, 90, -90, 0]))[:3, 3], atol=1e-12)


def test_ik_json_round_trip(kin):
    q0 = np.array([-1.4, 1.6, -1.8, 0.1])
    p = kin.tool_point(q0)
    phi = kin.pitch(q0)
    r = run("ik", *map(str, p), "--phi", str(phi), "--near", *map(str, q0), "--json")
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    np.testing.assert_allclose(data["q"], q0, atol=1e-9)
    assert {s["branch"] for s in data["solutions"]} <= {
        "front-elbow-down",
        "front-elbow-up",
        "back-elbow-down",
        "back-elbow-up",
    }
    assert any(s["within_limits"] for s in data["solutions"])


def test_ik_unreachable_exit_3():
    r = run("ik", "1", "0", "0.023", "--phi", "0", "--json")
    assert r.returncode == 3
    data = json.loads(r.stdout)
    assert data["error"] == "unreachable"
    assert data["miss_m"] == pytest.approx(0.6346, abs=1e-4)


@pytest.mark.parametrize(
    "args",
    [
        ("fk", "0", "0", "0"),
        ("fk", "0", "0", "nan", "0"),
        ("ik", "x", "0", "0"),
        ("ik", "0", "0", "0", "--phi", "inf"),
        ("frobnicate",),
        ("fk", "0", "0", "0", "0", "--params", "/nonexistent.toml"),
    ],
)
def test_bad_arguments_exit_2_one_line(args):
    r = run(*args)
    assert r.returncode == 2
    assert "Traceback" not in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1


def test_model_writes_urdf(tmp_path, params):
    out = tmp_path / "arm.urdf"
    r = run("model", "--urdf", str(out))
    assert r.returncode == 0, r.stderr
    assert out.read_text() == params.arm_urdf.read_text()


def test_help_mentions_units():
    for cmd in ("fk", "ik", "model"):
        r = run(cmd, "--help")
        assert r.returncode == 0
        assert re.search(r"\b(m|rad|kg)\b", r.stdout)
