"""Recursive Newton-Euler inverse dynamics of a serial chain of revolute joints, batched
over many states at once in numpy: the arm's torques along a whole path in one call
instead of one Drake call per point.

`SerialChain.from_plant` reads the chain from a finalized MultibodyPlant (each joint's
fixed pose in its parent body and its axis, each body's spatial inertia, bodies welded to
a link folded into it); `SerialChain.inverse_dynamics(q, qd, qdd)` takes (N, n) arrays in
rad, rad/s, rad/s^2 and returns (N, n) joint torques in N m, gravity included. Frames and
vectors are expressed in the chain's root frame (the plant's world W).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _skew_cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (N, 3) arrays."""
    return np.stack(
        [
            a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1],
            a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
            a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0],
        ],
        axis=1,
    )


def _axis_rotations(axis: np.ndarray, q: np.ndarray) -> np.ndarray:
    """R (N, 3, 3) of angles q (N,) rad about the unit `axis` (3,) (Rodrigues)."""
    k = np.asarray(axis, dtype=float)
    K = np.array([[0.0, -k[2], k[1]], [k[2], 0.0, -k[0]], [-k[1], k[0], 0.0]])
    s, c = np.sin(q)[:, None, None], np.cos(q)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


@dataclass(frozen=True)
class ChainLink:
    """One revolute joint and the body it moves: the joint frame's pose in the parent body
    (R_PJ, p_PJ, m), its axis in the joint frame, and the body's mass (kg), centre of mass
    (m) and rotational inertia about it (kg m^2), in the body frame (which is the joint's
    child frame)."""

    R_PJ: np.ndarray
    p_PJ: np.ndarray
    axis: np.ndarray
    mass: float
    p_BoBcm: np.ndarray
    I_Bcm: np.ndarray


class SerialChain:
    """Revolute joints in series from a fixed root; gravity `g_W` (m/s^2) in the root frame."""

    def __init__(self, links: list[ChainLink], g_W: np.ndarray):
        self.links = links
        self.g_W = np.asarray(g_W, dtype=float)

    @classmethod
    def from_plant(cls, plant, joint_names: list[str]) -> SerialChain:
        """The chain of `joint_names` (revolute, each the child of the one before, the first
        on a body welded to the world) from a finalized plant at its default parameters.
        ValueError when the plant is not such a chain."""
        from pydrake.multibody.tree import RevoluteJoint, SpatialInertia, WeldJoint

        context = plant.CreateDefaultContext()
        joints = [plant.GetJointByName(n) for n in joint_names]
        links = []
        for k, j in enumerate(joints):
            if not isinstance(j, RevoluteJoint):
                raise ValueError(f"joint {j.name()} is a {j.type_name()}, not revolute")
            if not j.frame_on_child().GetFixedPoseInBodyFrame().IsExactlyIdentity():
                raise ValueError(f"joint {j.name()}'s frame on its child body is not the body frame")
            if k and j.parent_body().index() != joints[k - 1].child_body().index():
                raise ValueError(f"joint {j.name()} does not follow {joints[k - 1].name()}")
            child = j.child_body()
            M = child.CalcSpatialInertiaInBodyFrame(context)
            welded = [
                w
                for w in (plant.get_joint(i) for i in plant.GetJointIndices())
                if isinstance(w, WeldJoint) and w.parent_body().index() == child.index()
            ]
            for w in welded:  # a body welded to this one moves with it
                M_C = w.child_body().CalcSpatialInertiaInBodyFrame(context)
                if M_C.get_mass() == 0.0:
                    continue
                X_BC = w.frame_on_parent().GetFixedPoseInBodyFrame() @ (
                    w.frame_on_child().GetFixedPoseInBodyFrame().inverse()
                )
                M = SpatialInertia(M)
                M += M_C.ReExpress(X_BC.rotation()).Shift(-X_BC.translation())
            mass = float(M.get_mass())
            p_cm = np.asarray(M.get_com())
            I_Bo = M.CalcRotationalInertia().CopyToFullMatrix3()
            I_cm = I_Bo - mass * (float(p_cm @ p_cm) * np.eye(3) - np.outer(p_cm, p_cm))
            X_PJ = j.frame_on_parent().GetFixedPoseInBodyFrame()
            links.append(
                ChainLink(
                    X_PJ.rotation().matrix(),
                    X_PJ.translation().copy(),
                    np.asarray(j.revolute_axis(), dtype=float),
                    mass,
                    p_cm,
                    I_cm,
                )
            )
        root = joints[0].parent_body()
        X_WR = plant.EvalBodyPoseInWorld(context, root)
        if not X_WR.IsNearlyIdentity(1e-12):
            raise ValueError(f"the chain's root body {root.name()} is not at the world's origin")
        return cls(links, plant.gravity_field().gravity_vector())

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """Torques (N, n) N m for states q (N, n) rad, qd (N, n) rad/s, qdd (N, n) rad/s^2."""
        q, qd, qdd = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, qd, qdd))
        N, n = q.shape
        R = np.broadcast_to(np.eye(3), (N, 3, 3))
        p = np.zeros((N, 3))
        w = np.zeros((N, 3))
        dw = np.zeros((N, 3))
        a = np.broadcast_to(-self.g_W, (N, 3)).copy()  # gravity as the root's acceleration
        frames = []
        for i, L in enumerate(self.links):
            p_new = p + R @ L.p_PJ
            a = a + _skew_cross(dw, p_new - p) + _skew_cross(w, _skew_cross(w, p_new - p))
            R = R @ L.R_PJ @ _axis_rotations(L.axis, q[:, i])
            z = R @ L.axis
            w_prev = w
            w = w + z * qd[:, i : i + 1]
            dw = dw + z * qdd[:, i : i + 1] + _skew_cross(w_prev, z * qd[:, i : i + 1])
            p = p_new
            r_cm = R @ L.p_BoBcm
            a_cm = a + _skew_cross(dw, r_cm) + _skew_cross(w, _skew_cross(w, r_cm))
            I_W = R @ L.I_Bcm @ np.swapaxes(R, 1, 2)
            F = L.mass * a_cm
            Iw = np.einsum("nij,nj->ni", I_W, w)
            Nm = np.einsum("nij,nj->ni", I_W, dw) + _skew_cross(w, Iw)
            frames.append((p, z, r_cm, F, Nm))
        tau = np.zeros((N, n))
        f_next = np.zeros((N, 3))
        n_next = np.zeros((N, 3))
        p_next = None
        for i in range(n - 1, -1, -1):
            p_i, z, r_cm, F, Nm = frames[i]
            n_i = Nm + n_next + _skew_cross(r_cm, F)
            if p_next is not None:
                n_i = n_i + _skew_cross(p_next - p_i, f_next)
            f_next = F + f_next
            n_next = n_i
            p_next = p_i
            tau[:, i] = np.einsum("ni,ni->n", n_i, z)
        return tau
