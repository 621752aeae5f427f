"""Eye-in-hand visual servoing for the final approach.

The camera rides on the tool, so everything is expressed in the tool frame E, where the
arm's joint errors do not enter: the hole seen by the camera (p_C, axis n_C) is carried
into E through the camera mount X_EC (corrected for the mount offset that the peg's image
reveals), and the goal is the hole's mouth on the tool's axis, `standoff` ahead of the
tip, with the hole's axis along the tool's. Two control laws, selectable:

- PBVS (position-based): the E-frame twist is lambda * (position error, axis error).
- IBVS (image-based): the hole's image point (x, y) and its depth Z are driven to the
  image of the goal point with the point interaction matrix L (the classic
  v_C = -lambda L^+ (s - s*)); the axis is aligned as in PBVS (a 2.5-D scheme).

Joint velocities come from the arm's Jacobian (damped least squares), within the servo
speed limits. Units: m, rad, s.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from pegbot.planning.kinematics import ArmKinematics

DAMPING = 1e-6
ROTATION_WEIGHT_M = 0.03  # a radian of axis error weighs like this many metres of position error


@dataclass(frozen=True)
class ServoGains:
    """Gain (1/s), convergence thresholds (m, rad) and the share of the servo speed to use."""

    gain: float = 8.0
    lateral_tol_m: float = 1e-3  # about the tool motion of one PCA9685 count; half the clearance
    # with the yaw held (the car takes the sideways error): the error above or below the
    # axis left to the three pitch joints, whose counts together place the tip finer
    vertical_tol_m: float = 3e-4
    axial_tol_m: float = 1e-3
    angle_tol_rad: float = 0.02
    speed_share: float = 0.5


@dataclass
class VisualServoStep:
    """One control step: joint velocity (rad/s) and the errors it acts on."""

    qd: np.ndarray
    position_error_m: np.ndarray  # in E
    angle_error_rad: float
    image_error_px: float
    converged: bool
    p_E: np.ndarray  # the hole's mouth in E (m), as this frame saw it
    n_E: np.ndarray  # the hole's axis in E (unit)
    vertical_error_m: float = math.nan  # the lateral error's part out of the horizontal (m)
    yaw_held: bool = False

    def tolerance_score(self, gains: ServoGains) -> float:
        """The largest of the lateral (with the yaw held: vertical), axial and angle errors
        over their tolerances: <= 1 means within every tolerance."""
        e = self.position_error_m
        lateral = (
            abs(self.vertical_error_m) / gains.vertical_tol_m
            if self.yaw_held
            else float(np.hypot(e[1], e[2])) / gains.lateral_tol_m
        )
        return max(lateral, abs(e[0]) / gains.axial_tol_m, self.angle_error_rad / gains.angle_tol_rad)


def sideways_miss_m(
    q: np.ndarray, kin: ArmKinematics, p_E: np.ndarray, n_E: np.ndarray, depth_m: float
) -> float:
    """How far (m) the hole's axis, `depth_m` inside its mouth, lies beside the tool's axis,
    horizontally (positive toward +z_B x the tool's horizontal direction, i.e. to the tool's
    left): the miss an insertion along the tool's axis would make there, which only the yaw
    or the car can take out. The mouth p_E (m) and axis n_E (unit, into the board) in E."""
    T_E = np.array([*kin.p_ET, 0.0])
    n = n_E / np.linalg.norm(n_E)
    P = p_E + depth_m * n  # the axis that deep
    miss_E = P - T_E
    miss_E[0] = 0.0  # across the tool's axis only
    R_BE = kin.fk(q)[:3, :3]
    yaw = float(q[0])
    h_B = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
    return float(h_B @ (R_BE @ miss_E))


@dataclass(frozen=True)
class AxisSample:
    """What the servo saw from one held configuration: q (rad), the hole's mouth p_E (m)
    and axis n_E (unit), in E."""

    q: np.ndarray
    p_E: np.ndarray
    n_E: np.ndarray
    car_m: float = 0.0  # how far the car had rolled along +x_B by then (m, from the approach's start)


def interaction_matrix(x: float, y: float, Z: float) -> np.ndarray:
    """Point interaction matrix (2 x 6), camera twist [v; w] -> (xdot, ydot), normalised coords."""
    return np.array(
        [
            [-1.0 / Z, 0.0, x / Z, x * y, -(1.0 + x * x), y],
            [0.0, -1.0 / Z, y / Z, 1.0 + y * y, -x * y, -x],
        ]
    )


class VisualServo:
    """PBVS or IBVS for the 4-joint arm, given the hole seen in the camera."""

    def __init__(
        self,
        kin: ArmKinematics,
        X_EC: np.ndarray,
        intr,
        speed_limits: np.ndarray,
        mode: str = "pbvs",
        gains: ServoGains | None = None,
    ):
        if mode not in ("pbvs", "ibvs"):
            raise ValueError(f"visual servo mode must be 'pbvs' or 'ibvs', got {mode!r}")
        self.kin, self.X_EC, self.intr, self.mode = kin, np.asarray(X_EC, float), intr, mode
        self.gains = gains or ServoGains()
        self.qd_max = self.gains.speed_share * np.asarray(speed_limits, float)

    def _solve(self, J: np.ndarray, twist: np.ndarray) -> np.ndarray:
        qd = J.T @ np.linalg.solve(J @ J.T + DAMPING * np.eye(J.shape[0]), twist)
        scale = np.max(np.abs(qd) / self.qd_max)
        return qd / scale if scale > 1.0 else qd

    def goal_in_E(self, standoff_m: float) -> np.ndarray:
        ox, oy = self.kin.p_ET
        return np.array([ox + standoff_m, oy, 0.0])

    def step(
        self, q: np.ndarray, p_C: np.ndarray, n_C: np.ndarray, standoff_m: float, hold_yaw: bool = False
    ) -> VisualServoStep:
        """Joint velocity that moves the tool toward the pre-insert pose seen in this frame;
        with `hold_yaw`, of the pitch joints alone (the yaw's rate is 0: the car's tracks
        take the sideways error)."""
        R_EC, p_EC = self.X_EC[:3, :3], self.X_EC[:3, 3]
        p_E = R_EC @ p_C + p_EC
        n_E = R_EC @ n_C
        n_E /= np.linalg.norm(n_E)
        goal = self.goal_in_E(standoff_m)
        e_p = p_E - goal
        axis_err = np.cross([1.0, 0.0, 0.0], n_E)
        angle = float(np.arcsin(min(1.0, np.linalg.norm(axis_err))))
        X_BE = self.kin.fk(q)
        R_BE = X_BE[:3, :3]
        J = self.kin.jacobian(q)  # [w; v] of the tool point in B
        # the E-frame origin's linear velocity equals the tool point's when p_ET = 0;
        # otherwise shift it: v_E = v_T - w x (R_BE p_ET)
        r = R_BE @ np.array([*self.kin.p_ET, 0.0])
        J_E = J.copy()
        J_E[3:] -= np.cross(J[:3].T, r).T
        if hold_yaw:
            J_E[:, 0] = 0.0
        goal_C = np.linalg.solve(self.X_EC, np.append(goal, 1.0))[:3]
        s = p_C[:2] / p_C[2]
        s_star = goal_C[:2] / goal_C[2]
        image_err_px = float(np.hypot((s - s_star)[0] * self.intr.fx, (s - s_star)[1] * self.intr.fy))
        lam = self.gains.gain
        w_E = lam * axis_err
        if self.mode == "pbvs":
            v_E = lam * e_p
        else:
            L = interaction_matrix(s[0], s[1], p_C[2])
            # depth row: the point's Z must reach the goal's (Zdot = -v_z + y Z w_x - x Z w_y)
            Lz = np.array([0.0, 0.0, -1.0, s[1] * p_C[2], -s[0] * p_C[2], 0.0])
            Lfull = np.vstack([L, Lz])
            e = np.array([*(s - s_star), p_C[2] - goal_C[2]])
            w_C = R_EC.T @ w_E
            # the translational part solves the image and depth errors given the rotation
            A, B = Lfull[:, :3], Lfull[:, 3:]
            v_C = np.linalg.lstsq(A, -lam * e - B @ w_C, rcond=None)[0]
            v_E = R_EC @ v_C - np.cross(w_E, p_EC)  # camera origin velocity -> E origin velocity
        # The arm only points its tool radially: a sideways error can only be taken out by
        # yawing, which also turns the axis; weigh position over angle so that it is.
        W = np.array([ROTATION_WEIGHT_M] * 3 + [1.0] * 3)
        twist_B = np.concatenate([R_BE @ w_E, R_BE @ v_E])
        qd = self._solve(W[:, None] * J_E, W * twist_B)
        g = self.gains
        lateral_B = R_BE @ np.array([0.0, e_p[1], e_p[2]])
        h_B = np.array([-math.sin(q[0]), math.cos(q[0]), 0.0])
        vertical = float(np.sqrt(max(0.0, lateral_B @ lateral_B - (lateral_B @ h_B) ** 2)))
        lateral_ok = vertical < g.vertical_tol_m if hold_yaw else np.hypot(e_p[1], e_p[2]) < g.lateral_tol_m
        converged = bool(abs(e_p[0]) < g.axial_tol_m and lateral_ok and angle < g.angle_tol_rad)
        return VisualServoStep(
            qd, e_p, angle, image_err_px, converged, p_E, n_E, vertical_error_m=vertical, yaw_held=hold_yaw
        )


@dataclass(frozen=True)
class InsertionLine:
    """The straight insertion that the servo's own approach traced: from the tool point
    now to `end_B` (m, in B as the model reckons it), `length_m` long along `direction_B`;
    and the hole's axis as the samples saw it (mouth `mouth_B`, m, and unit `axis_B` into
    the hole, in B), which the insertion's peg is checked against."""

    direction_B: np.ndarray
    end_B: np.ndarray
    length_m: float
    rms_m: float  # scatter of the samples about the fitted axis
    samples: int
    mouth_B: np.ndarray
    axis_B: np.ndarray


def seen_hole_B(kin: ArmKinematics, q: np.ndarray, p_E: np.ndarray, n_E: np.ndarray):
    """The hole seen from configuration q (rad), its mouth p_E (m) and axis n_E in E,
    carried into B by the model: (mouth (m), unit axis into the hole)."""
    X_BE = kin.fk(np.asarray(q, dtype=float))
    n = X_BE[:3, :3] @ n_E
    return X_BE[:3, :3] @ p_E + X_BE[:3, 3], n / np.linalg.norm(n)


def learned_insertion_line(
    kin: ArmKinematics,
    samples: list[AxisSample],
    q_now: np.ndarray,
    depth_m: float,
    min_samples: int = 10,
    min_span_m: float = 0.01,
    max_rms_m: float = 0.001,
    max_turn_rad: float = 0.2,
    hold_yaw: bool = True,
    car_m: float = 0.0,
    miss_m: float = 0.0,
) -> InsertionLine | None:
    """The hole's axis in the model's B frame, learned while the servo closed in, and the
    line from the tool now to `depth_m` inside the hole along it.

    Each sample (q, p_E, n_E) is a configuration the servos held (rad) and the hole the
    camera saw from there (mouth p_E in m and axis n_E, in E). The point of the seen axis
    abreast of the tool, carried into B by the model, lies on the axis as the model sees it
    at that configuration; a fit of these points against the seen standoff gives the line
    to follow, so a joint offset that bends the model's straight line (a wrist offset turns
    the tool's axis away from its motion) is followed rather than suffered. None when the
    samples are too few, too close together or too scattered, or the line turns more than
    `max_turn_rad` from the tool's axis (joint offsets of 2 deg each turn the model's axis
    some 0.1 rad from the true one): then insert along the tool's axis. The car may have
    rolled between samples (`car_m`: how far it has now, m, each sample's own in it):
    each sample is carried into the B frame of now.

    With `hold_yaw`, only the fit's part in the vertical plane of the tool's axis (the
    pitch joints' plane) is followed: sideways the line stays on the tool's axis, so the yaw
    servo, whose one PCA9685 count moves the tip some 2 mm, holds the count the servo
    settled on instead of stepping (and the fit's sideways scatter is not extrapolated);
    the hole's axis as seen (`mouth_B`, `axis_B`) is then the fit's in that plane, beside it
    by `miss_m` (m, the car's last measured sideways miss at depth, `sideways_miss_m`)."""
    if len(samples) < min_samples:
        return None
    T_E = np.array([*kin.p_ET, 0.0])
    A_B, d = [], []
    for sample in samples:
        q, p_E = sample.q, sample.p_E
        n = sample.n_E / np.linalg.norm(sample.n_E)
        A_E = p_E + ((T_E - p_E) @ n) * n  # the seen axis, abreast of the tool
        X_BE = kin.fk(q)
        A_B.append(X_BE[:3, :3] @ A_E + X_BE[:3, 3] - [car_m - sample.car_m, 0.0, 0.0])
        d.append((p_E - T_E) @ n)  # standoff (m): the mouth's distance ahead of the tool
    A_B, d = np.array(A_B), np.array(d)
    if np.ptp(d) < min_span_m:
        return None
    D = np.stack([np.ones_like(d), d], 1)
    coef, *_ = np.linalg.lstsq(D, A_B, rcond=None)
    rms = float(np.sqrt(np.mean(np.sum((A_B - D @ coef) ** 2, axis=1))))
    end_B = coef[0] - depth_m * coef[1]  # standoff -depth: that far inside
    start_B = kin.tool_point(np.asarray(q_now, dtype=float))
    mouth, axis = coef[0], -coef[1] / np.linalg.norm(coef[1])  # the standoff shrinks going in
    if hold_yaw:  # onto the vertical plane through the yaw axis and the tool point
        yaw = math.atan2(start_B[1], start_B[0])
        h = np.array([-math.sin(yaw), math.cos(yaw), 0.0])
        end_B = end_B - ((end_B - start_B) @ h) * h
        mouth = mouth - ((mouth - start_B) @ h - miss_m) * h
        axis = axis - (axis @ h) * h
        axis /= np.linalg.norm(axis)
    line = end_B - start_B
    length = float(np.linalg.norm(line))
    direction = line / length
    turn = float(np.arccos(np.clip(direction @ kin.tool_direction(q_now), -1.0, 1.0)))
    if rms > max_rms_m or turn > max_turn_rad:
        return None
    return InsertionLine(direction, end_B, length, rms, len(samples), mouth, axis)
