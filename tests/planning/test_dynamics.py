"""Drake's inverse dynamics against an independent closed form of the static gravity torque."""

import dataclasses
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from pegbot.planning.dynamics import GRAVITY_M_S2, ArmDynamics

GRAVITY_TOL_NM = 1e-9


def _urdf_inertials(path):
    """(mass kg, COM m) of each link, read straight from the URDF text."""
    root = ET.parse(path).getroot()
    out = {}
    for link in root.iter("link"):
        inertial = link.find("inertial")
        if inertial is None:
            continue
        xyz = inertial.find("origin").get("xyz").split()
        out[link.get("name")] = (float(inertial.find("mass").get("value")), np.array([float(v) for v in xyz]))
    return out


def _rz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _closed_form_gravity(params, kin, q):
    """tau_j = -sum over bodies outboard of joint j of ((p_com - o_j) x m g) . z_j."""
    inertials = _urdf_inertials(params.arm_urdf)
    X_dh = kin.link_transforms(q)  # DH frames 1..4
    X_link = {"link1": _rz(q[0])}
    for i, name in enumerate(("link2", "link3", "link4")):
        X_link[name] = X_dh[i] @ _rz(q[i + 1])
    axes = [np.array([0, 0, 1.0])] + [X_dh[i][:3, 2] for i in range(3)]
    origins = [np.zeros(3)] + [X_dh[i][:3, 3] for i in range(3)]
    g = np.array([0, 0, -GRAVITY_M_S2])
    tau = np.zeros(4)
    order = ["link1", "link2", "link3", "link4"]
    for j in range(4):
        for name in order[j:]:
            m, c = inertials[name]
            p = (X_link[name] @ np.append(c, 1.0))[:3]
            tau[j] -= np.cross(p - origins[j], m * g) @ axes[j]
    return tau


def test_gravity_matches_closed_form(params, kin, rng):
    dyn = ArmDynamics(params)
    for q in rng.uniform(params.limits.lower, params.limits.upper, (300, 4)):
        np.testing.assert_allclose(
            dyn.gravity_torque(q), _closed_form_gravity(params, kin, q), atol=GRAVITY_TOL_NM
        )


def test_horizontal_arm_needs_a_large_share_of_stall_torque(params):
    dyn = ArmDynamics(params)
    tau = dyn.gravity_torque([-np.pi / 2, 0.0, 0.0, 0.0])
    assert 0.5 * params.servo.stall_torque() < tau[1] < params.servo.stall_torque()


def test_inverse_dynamics_is_linear_in_acceleration(params, rng):
    dyn = ArmDynamics(params)
    q, qd = rng.uniform(-1, 1, 4), rng.uniform(-1, 1, 4)
    a1, a2 = rng.uniform(-5, 5, 4), rng.uniform(-5, 5, 4)
    t0 = dyn.inverse_dynamics(q, qd, np.zeros(4))
    t1, t2 = dyn.inverse_dynamics(q, qd, a1), dyn.inverse_dynamics(q, qd, a2)
    t12 = dyn.inverse_dynamics(q, qd, a1 + a2)
    np.testing.assert_allclose(t12 - t0, (t1 - t0) + (t2 - t0), atol=1e-12)
    # the mass matrix (from these differences) is symmetric positive definite
    M = np.column_stack([dyn.inverse_dynamics(q, qd, e) - t0 for e in np.eye(4)])
    np.testing.assert_allclose(M, M.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(M) > 0)


def test_torque_limit_follows_voltage(params):
    dyn = ArmDynamics(params)
    assert dyn.torque_limits(4.8)[1] == pytest.approx(0.8 * 0.92)
    assert dyn.torque_limits(6.0)[1] == pytest.approx(0.8 * 1.08)
    margin = dyn.torque_limits() - np.abs([0.0, 0.9, 0.1, 0.0])
    assert np.argmin(margin) == 1 and margin[1] == pytest.approx(0.864 - 0.9)


def test_heavier_camera_means_more_torque(params, tmp_path):
    original = params.arm_urdf.read_text()
    assert '<mass value="0.112"/>' in original
    text = original.replace('<mass value="0.112"/>', '<mass value="0.212"/>')
    urdf = tmp_path / "heavy.urdf"
    urdf.write_text(text)
    heavy = ArmDynamics(dataclasses.replace(params, arm_urdf=urdf), urdf=str(urdf))
    light = ArmDynamics(params)
    q = [-np.pi / 2, 0.3, -0.2, 0.0]
    assert heavy.gravity_torque(q)[1] > light.gravity_torque(q)[1] + 0.05
