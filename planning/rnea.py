"""Recursive Newton-Euler inverse dynamics of a serial chain of revolute joints, batched
over many states at once in numpy: the arm's torques along a whole path in one call
instead of one Drake call per point.

`SerialChain.from_plant` reads the chain from a finalized MultibodyPlant (each joint's
fixed pose in its parent body and its axis, each body's spatial inertia, bodies welded to
a link folded into it); `SerialChain.inverse_dynamics(q, qd, qdd)` takes (N, n) arrays in
rad, rad/s, rad/s^2 and returns (N, n) joint torques in N m, gravity included (the root
frame is the plant's world W; each body's motion and forces are propagated in its own frame).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Column-wise cross product of (3, N) arrays."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    np.multiply(a[1], b[2], out=out[0])
    out[0] -= a[2] * b[1]
    np.multiply(a[2], b[0], out=out[1])
    out[1] -= a[0] * b[2]
    np.multiply(a[0], b[1], out=out[2])
    out[2] -= a[1] * b[0]
    return out


def _skew(v: np.ndarray) -> np.ndarray:
    """[v]x (3, 3): [v]x @ u = v x u."""
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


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
        # per link, with R_PB(q) = R_PJ Rot(k, q) = R_PJ (cos q I + sin q [k]x + (1 - cos q) k k'):
        # to_child @ v stacks the three terms of R_PB' v, to_parent @ v those of R_PB v
        # and [x]x' @ v = v x x for the joint offset p_PJ, the centre of mass and the axis
        self._to_child, self._to_parent, self._skews = [], [], []
        for L in links:
            K, kk = _skew(L.axis), np.outer(L.axis, L.axis)
            self._to_child.append(np.vstack([L.R_PJ.T, -K @ L.R_PJ.T, kk @ L.R_PJ.T]))
            self._to_parent.append(np.vstack([L.R_PJ, L.R_PJ @ K, L.R_PJ @ kk]))
            self._skews.append((_skew(L.p_PJ), _skew(L.p_BoBcm), K))

    @classmethod
    def from_plant(cls, plant, joint_names: list[str]) -> SerialChain:
        """The chain of `joint_names` (revolute, each the child of the one before, the first
        on a body welded to the world) from a finalized plant at its default parameters.
        ValueError when the plant is not such a chain."""
        from pydrake.multibody.tree import RevoluteJoint, WeldJoint

        context = plant.CreateDefaultContext()
        joints = [plant.GetJointByName(n) for n in joint_names]
        welds = [w for w in (plant.get_joint(i) for i in plant.GetJointIndices()) if isinstance(w, WeldJoint)]
        links = []
        for k, j in enumerate(joints):
            if not isinstance(j, RevoluteJoint):
                raise ValueError(f"joint {j.name()} is a {j.type_name()}, not revolute")
            if not j.frame_on_child().GetFixedPoseInBodyFrame().IsExactlyIdentity():
                raise ValueError(f"joint {j.name()}'s frame on its child body is not the body frame")
            if k and j.parent_body().index() != joints[k - 1].child_body().index():
                raise ValueError(f"joint {j.name()} does not follow {joints[k - 1].name()}")
            child = j.child_body()
            # the bodies welded to this one, and those welded to them, move with it
            bodies, k_b = [child.index()], 0
            while k_b < len(bodies):
                bodies += [w.child_body().index() for w in welds if w.parent_body().index() == bodies[k_b]]
                k_b += 1
            M = plant.CalcSpatialInertia(context, child.body_frame(), bodies)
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
        """Torques (N, n) N m for states q (N, n) rad, qd (N, n) rad/s, qdd (N, n) rad/s^2.

        Each body's velocity, acceleration and forces are propagated in its own frame, as
        (3, N) columns: constant matrices act on all states in one product."""
        q, qd, qdd = (np.atleast_2d(np.asarray(x, dtype=float)) for x in (q, qd, qdd))
        N, n = q.shape
        cos, sin = np.cos(q).T.copy(), np.sin(q).T.copy()
        qd, qdd = qd.T, qdd.T
        w = np.zeros((3, N))
        dw = np.zeros((3, N))
        a = np.broadcast_to(-self.g_W[:, None], (3, N))  # gravity as the root's acceleration
        bodies = []
        for i, L in enumerate(self.links):
            k = L.axis[:, None]
            P, C, K = self._skews[i]
            Sp, Sc = P.T, C.T
            a_o = a + Sp @ dw + _cross(w, Sp @ w)
            c, s = np.tile(cos[i], 3), np.tile(sin[i], 3)
            X = self._to_child[i] @ np.hstack([w, dw, a_o])
            local = X[0:3] * c + X[3:6] * s + X[6:9] * (1.0 - c)
            w_in, dw_in, a = local[:, :N], local[:, N : 2 * N], local[:, 2 * N :]
            w = w_in + k * qd[i]
            dw = dw_in + k * qdd[i] + (K.T @ w_in) * qd[i]
            a_cm = a + Sc @ dw + _cross(w, Sc @ w)
            F = L.mass * a_cm
            Nm = L.I_Bcm @ dw + _cross(w, L.I_Bcm @ w)
            bodies.append((F, Nm))
        tau = np.empty((n, N))
        f = nm = None
        for i in range(n - 1, -1, -1):
            L = self.links[i]
            F, Nm = bodies[i]
            f_i, n_i = F, Nm + self._skews[i][1] @ F
            if f is not None:
                c, s = np.tile(cos[i + 1], 2), np.tile(sin[i + 1], 2)
                X = self._to_parent[i + 1] @ np.hstack([f, nm])
                back = X[0:3] * c + X[3:6] * s + X[6:9] * (1.0 - c)
                f_c, n_c = back[:, :N], back[:, N:]
                f_i = f_i + f_c
                n_i = n_i + n_c + self._skews[i + 1][0] @ f_c
            f, nm = f_i, n_i
            tau[i] = L.axis @ n_i
        return tau.T
