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


CALIBRATED_FK_TOL_M = 1e-9  # Drake's FK of the written URDF against the calibrated model's


def test_model_writes_the_calibrated_urdf_that_drake_parses(tmp_path, params, rng):
    """The URDF `model --urdf` writes, parsed by Drake: the camera's optical frame where the
    calibrated model has it at every configuration, the limits those in force."""
    from pydrake.multibody.parsing import Parser
    from pydrake.multibody.plant import MultibodyPlant

    from pegbot.models import load_robot_params
    from pegbot.models.calibration import arm_overlay, write_calibration
    from pegbot.planning.kinematics import ArmKinematics

    cal = tmp_path / "calibration.toml"
    overlay = arm_overlay(params, [0.02, -0.03, 0.04, 0.05], [0.004, -0.002, 0.003], [0.02, -0.01, 0.03])
    write_calibration(cal, overlay, {"method": "test"})
    calibrated = load_robot_params(None, cal)
    out = tmp_path / "arm.urdf"
    r = run("model", "--urdf", str(out), "--calibration", str(cal))
    assert r.returncode == 0, r.stderr
    plant = MultibodyPlant(0.0)
    Parser(plant).AddModels(str(out))
    plant.Finalize()
    ctx = plant.CreateDefaultContext()
    base = plant.GetFrameByName(calibrated.base_frame)
    camera = plant.GetFrameByName("camera_color_optical_frame")
    kin = ArmKinematics.from_params(calibrated)
    for _ in range(20):
        q = rng.uniform(calibrated.limits.lower, calibrated.limits.upper)
        for name, value in zip(calibrated.joint_names, q, strict=True):
            plant.GetJointByName(name).set_angle(ctx, value)
        X = plant.CalcRelativeTransform(ctx, base, camera).GetAsMatrix4()
        assert np.allclose(X, kin.fk(q) @ calibrated.camera.X_EC, atol=CALIBRATED_FK_TOL_M)
    for k, name in enumerate(calibrated.joint_names):
        j = plant.GetJointByName(name)
        assert j.position_lower_limits()[0] == calibrated.limits.lower[k]
        assert j.position_upper_limits()[0] == calibrated.limits.upper[k]


def test_help_mentions_units():
    for cmd in ("fk", "ik", "model"):
        r = run(cmd, "--help")
        assert r.returncode == 0
        assert re.search(r"\b(m|rad|kg)\b", r.stdout)


def test_ik_with_drakes_solver_gives_the_closed_forms_chosen_angles():
    """`--solver drake` on the URDF, the tool's direction from --phi: the same angles as
    the closed form's chosen branch (1e-6 rad); without a direction it is a usage error,
    out of reach an error naming how near it came (exit 3)."""
    closed = json.loads(run("ik", "0.05", "-0.2", "0.05", "--phi", "0", "--json").stdout)
    r = run(
        "ik",
        "0.05",
        "-0.2",
        "0.05",
        "--phi",
        "0",
        "--solver",
        "drake",
        "--near",
        *map(str, closed["q"]),
        "--json",
    )
    assert r.returncode == 0, r.stderr
    assert np.allclose(json.loads(r.stdout)["q"], closed["q"], atol=1e-6)
    r = run("ik", "0.05", "-0.2", "0.05", "--solver", "drake")
    assert r.returncode == 2 and "--axis" in r.stderr and r.stderr.count("\n") == 1
    r = run("ik", "1", "0", "0", "--solver", "drake", "--axis", "1", "0", "0")
    assert r.returncode == 3 and "starts" in r.stdout + r.stderr
