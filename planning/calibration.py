"""Kinematic and hand-eye calibration: the four joint offsets, the camera's mount, the
PCA9685's oscillator and the board's pose, from views of a ChArUco board taken with the
arm at chosen poses and the car at two or more stops along its path.

The model of view i, taken at car stop k(i) with the joints commanded through counts whose
pulses are P_i (us) and whose angles, as the model reckons them, are q_i (rad):

    q_true = q_i + delta + P_i * g / u + sag_i - a_i * b
                            (u: each servo's us per rad, signed; g = true pulse / commanded
                            pulse - 1; sag_i: the weight's bend, known; a_i = +1 for a joint
                            that came from below, -1 from above; b: half the servos' play)
    X_BC'  = X_BE(q_true) X_EC X_CC'(r, t)       (the camera as mounted)
    X_BK   = T(-s_k x_B) X_BK0                   (the car moved s_k along its x axis)
    uv     = project(X_BC'^-1 X_BK p_K)          (each corner p_K of the board, px)

and, for each sighting of the peg in the camera's own view, the peg's tip in C:
p_C = X_CC'^-1 X_EC^-1 p_ET. A robust (soft-L1) least squares over the reprojection errors
(px) and the peg's (scaled by its scatter) gives every unknown with its standard deviation.

What the views cannot tell apart, and what the procedure does about it:
- the yaw offset and the board turned about the vertical: at one car stop, every view of a
  yaw offset is a view of a turned board. The car's travel along its own x axis moves the
  board along x_B, which the arm sees turned by the yaw offset: two stops or more separate
  them (the travel itself is an unknown: the tracks slip). With one stop, the yaw offset is
  held at 0 and the result says so.
- the wrist offset and the camera's rotation about the wrist axis: the camera rides on the
  last link, so the board's views see only their sum (and the camera's swing about the
  axis). The peg is fixed to the same link and seen by the camera: its place in C pins the
  mount and so the wrist offset. Without peg sightings, the wrist offset is held at 0 and
  the camera's mount absorbs it.
- the oscillator's scale and the joint offsets: a pulse too short by a share g turns every
  joint by P g / u, mostly a constant (an offset) and partly proportional to the pulse: it is
  told apart by views that spread every joint over its range, and weakly; its standard
  deviation says how well.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pegbot.models.calibration import rotvec_pose
from pegbot.models.params import CameraIntrinsics
from pegbot.planning.exceptions import CalibrationError
from pegbot.planning.kinematics import ArmKinematics

MIN_VIEWS = 8  # fewer views with the board in sight: no calibration
MAX_RESIDUAL_PX = 1.5  # RMS reprojection error beyond this: the model does not fit
# standard deviations beyond these: the estimate is reported as poorly determined
WELL_DETERMINED = {
    "yaw_rad": np.radians(0.5),
    "pitch_rad": np.radians(0.3),
    "camera_m": 1e-3,
    "camera_rad": np.radians(0.3),
}
# a view fitting worse than this (RMS px) and than OUTLIER_VIEW_RATIO times the median view
# is dropped and the solve rerun (a joint against something, a bad detection)
OUTLIER_VIEW_PX = 1.0
OUTLIER_VIEW_RATIO = 4.0
# the peg's sightings are never trusted beyond this (m, per axis of C): across the optical
# axis its depth points pin it to some 0.02 mm in simulation; along it, the silhouette's top
# alone, biased by the camera's rotation by up to ~1 mm
PEG_SIGMA_FLOOR_M = np.array([1e-4, 1e-4, 2e-3])
# a sighting of the peg further than this many scaled MADs from their median on an axis of
# C (and than PEG_OUTLIER_FLOOR_M) is left out: depth at the board's edge behind the peg
PEG_OUTLIER_MADS = 4.0
PEG_OUTLIER_FLOOR_M = np.array([3e-4, 3e-4, 3e-3])
LOSS_SCALE_PX = 1.0  # soft-L1: residuals beyond this count linearly

PARAMETERS = (
    ("joint_offsets_rad", 4),
    ("camera_rotation_rad", 3),
    ("camera_offset_m", 3),
    ("pulse_gain", 1),
    ("half_play_rad", 1),
    ("board_rotation_rad", 3),
    ("board_position_m", 3),
)
_SLICES = {}
_i = 0
for _name, _n in PARAMETERS:
    _SLICES[_name] = slice(_i, _i + _n)
    _i += _n
N_FIXED_PARAMS = _i


def matrix_to_rotvec(R: np.ndarray) -> np.ndarray:
    """Rotation vector (3,) rad of a rotation matrix (any angle up to pi)."""
    from scipy.spatial.transform import Rotation

    U, _, Vt = np.linalg.svd(np.asarray(R, dtype=float))
    return Rotation.from_matrix(U @ Vt).as_rotvec()


def peg_inliers(tips_C: np.ndarray) -> np.ndarray:
    """Which sightings of the peg's tip (M, 3) m in C agree with the others (M,) bool: within
    PEG_OUTLIER_MADS scaled median absolute deviations of the median on every axis, or
    PEG_OUTLIER_FLOOR_M when they agree more closely than that."""
    tips = np.asarray(tips_C, dtype=float).reshape(-1, 3)
    if len(tips) < 3:
        return np.ones(len(tips), bool)
    med = np.median(tips, axis=0)
    mad = 1.4826 * np.median(np.abs(tips - med), axis=0)
    return np.all(np.abs(tips - med) <= np.maximum(PEG_OUTLIER_MADS * mad, PEG_OUTLIER_FLOOR_M), axis=1)


@dataclass(frozen=True)
class BoardView:
    """One view: the car's stop (0, 1, ...), the joint angles the commanded counts stand for
    in the model (4,) rad, their pulses (4,) us, the board's corners seen: ids (N,) and
    image points (N, 2) px, and how far the arm's weight bends each joint away from its
    servo's setpoint (4,) rad (holding torque over the servo's stiffness), and the side
    each joint came to its pose from (4,): +1 from below (where its holding torque is >= 0),
    -1 from above; the horn then rests at the same side of its play as gravity presses it."""

    stop: int
    q_model: np.ndarray
    pulse_us: np.ndarray
    ids: np.ndarray
    corners_px: np.ndarray
    sag_rad: np.ndarray = field(default_factory=lambda: np.zeros(4))
    approach: np.ndarray = field(default_factory=lambda: np.ones(4))


class CalibrationModel:
    """The measurement model above, for the arm `kin`, the nominal mount `X_EC` (4x4), the
    colour intrinsics, the board's corners in K (N, 3) m, each servo's us per rad (4,)
    and the peg's tip in E (3,) m."""

    def __init__(
        self,
        kin: ArmKinematics,
        X_EC: np.ndarray,
        intrinsics: CameraIntrinsics,
        corners_K: np.ndarray,
        us_per_rad: np.ndarray,
        p_E_tip: np.ndarray,
        stops: int,
    ):
        self.kin = kin
        self.X_EC = np.asarray(X_EC, dtype=float)
        self.intr = intrinsics
        self.corners_K = np.asarray(corners_K, dtype=float)
        self.us_per_rad = np.asarray(us_per_rad, dtype=float)
        self.p_E_tip = np.asarray(p_E_tip, dtype=float)
        self.stops = int(stops)
        self.n_params = N_FIXED_PARAMS + self.stops - 1

    def split(self, x: np.ndarray) -> dict:
        out = {name: x[s] for name, s in _SLICES.items()}
        out["car_travel_m"] = np.concatenate([[0.0], x[N_FIXED_PARAMS:]])
        return out

    def X_EC_true(self, x: np.ndarray) -> np.ndarray:
        s = self.split(x)
        return self.X_EC @ rotvec_pose(s["camera_rotation_rad"], s["camera_offset_m"])

    def X_BK(self, x: np.ndarray) -> np.ndarray:
        """The board's pose (4x4) in B at the first stop."""
        s = self.split(x)
        return rotvec_pose(s["board_rotation_rad"], s["board_position_m"])

    @property
    def K(self) -> np.ndarray:
        """The colour camera's matrix (3x3, px)."""
        return self.intr.K

    def pack(self, r: ArmCalibration) -> np.ndarray:
        """The parameter vector of a result (the inverse of `split`)."""
        x = np.zeros(self.n_params)
        x[_SLICES["joint_offsets_rad"]] = r.joint_offsets_rad
        x[_SLICES["camera_rotation_rad"]] = r.camera_rotation_rad
        x[_SLICES["camera_offset_m"]] = r.camera_offset_m
        x[_SLICES["pulse_gain"]] = 1.0 / r.oscillator_scale - 1.0
        x[_SLICES["half_play_rad"]] = r.half_play_rad
        x[_SLICES["board_rotation_rad"]] = matrix_to_rotvec(r.X_BK[:3, :3])
        x[_SLICES["board_position_m"]] = r.X_BK[:3, 3]
        x[N_FIXED_PARAMS:] = r.car_travel_m[1:]
        return x

    def wrist_turned(self, x: np.ndarray, h: float) -> np.ndarray:
        """`x` with the wrist offset larger by h (rad) and the mount that keeps the camera
        where it was in B: turning joint 4 by h moves E by X_EE' = Tx(-a4) Rz(h) Tx(a4) (DH,
        constant), so the camera sits at X_E'C = Tx(-a4) Rz(-h) Tx(a4) X_EC on the turned link;
        every view of the board stays the same."""
        a4 = self.kin.dh.a[3]
        Tm, Tp = np.eye(4), np.eye(4)
        Tm[0, 3], Tp[0, 3] = -a4, a4
        X_EC = Tm @ rotvec_pose([0.0, 0.0, -h], [0.0, 0.0, 0.0]) @ Tp @ self.X_EC_true(x)
        X_err = np.linalg.inv(self.X_EC) @ X_EC
        out = np.array(x, dtype=float).copy()
        out[_SLICES["joint_offsets_rad"].start + 3] += h
        out[_SLICES["camera_rotation_rad"]] = matrix_to_rotvec(X_err[:3, :3])
        out[_SLICES["camera_offset_m"]] = X_err[:3, 3]
        return out

    def X_CK(
        self,
        x: np.ndarray,
        stop: np.ndarray,
        q_model: np.ndarray,
        pulse_us: np.ndarray,
        sag_rad=0.0,
        approach=1.0,
    ) -> np.ndarray:
        """Board poses in the camera (V, 4, 4) for views at `stop` (V,), q_model (V, 4) rad,
        pulse_us (V, 4), sag_rad (V, 4) rad, approach (V, 4) +-1."""
        s = self.split(x)
        q = (
            q_model
            + s["joint_offsets_rad"]
            + pulse_us * s["pulse_gain"][0] / self.us_per_rad
            + sag_rad
            - approach * s["half_play_rad"][0]
        )
        X_BC = self.kin.fk(q) @ self.X_EC_true(x)
        X_BK = np.repeat(self.X_BK(x)[None], len(stop), axis=0)
        X_BK[:, 0, 3] -= s["car_travel_m"][np.asarray(stop, dtype=int)]
        return np.linalg.inv(X_BC) @ X_BK

    def project(self, X_CK: np.ndarray, ids=None) -> tuple[np.ndarray, np.ndarray]:
        """Image points (V, N, 2) px and depths (V, N) m of the board's corners (all, or `ids`)."""
        P = self.corners_K if ids is None else self.corners_K[ids]
        p = np.einsum("...ij,nj->...ni", X_CK[..., :3, :3], P) + X_CK[..., None, :3, 3]
        z = p[..., 2].copy()
        p[..., 2] = np.where(np.abs(z) < 1e-9, 1e-9, z)  # a corner in the camera's plane: far off
        return self.intr.project(p), z

    def peg_tip_C(self, x: np.ndarray) -> np.ndarray:
        """The peg's tip in C (3,) m as the mount `x` has it."""
        X = np.linalg.inv(self.X_EC_true(x))
        return X[:3, :3] @ self.p_E_tip + X[:3, 3]


@dataclass
class ArmCalibration:
    """The solve's result: estimates (the scenario's sign conventions: true - model), their
    standard deviations, what was held fixed and why, and how well the views fit."""

    joint_offsets_rad: np.ndarray
    camera_offset_m: np.ndarray
    camera_rotation_rad: np.ndarray
    oscillator_scale: float
    half_play_rad: float
    X_BK: np.ndarray
    car_travel_m: np.ndarray
    std: dict
    residual_px: float
    peg_residual_m: float | None
    views: int
    corners: int
    held: dict = field(default_factory=dict)
    nfev: int = 0
    view_rms_px: np.ndarray = field(default_factory=lambda: np.zeros(0))
    dropped_views: list = field(default_factory=list)
    peg_dropped: int = 0
    poorly_determined: list = field(default_factory=list)

    @property
    def play_rad(self) -> float:
        """The servos' measured play (rad): twice the half the solve estimates."""
        return 2 * self.half_play_rad

    def to_json(self) -> dict:
        return {
            "joint_offsets_rad": self.joint_offsets_rad.tolist(),
            "camera_offset_m": self.camera_offset_m.tolist(),
            "camera_rotation_rad": self.camera_rotation_rad.tolist(),
            "oscillator_scale": self.oscillator_scale,
            "servo_play_rad": self.play_rad,
            "std": {k: (v.tolist() if isinstance(v, np.ndarray) else v) for k, v in self.std.items()},
            "residual_px": self.residual_px,
            "peg_residual_m": self.peg_residual_m,
            "views": self.views,
            "corners": self.corners,
            "car_travel_m": self.car_travel_m.tolist(),
            "held": self.held,
            "dropped_views": self.dropped_views,
            "peg_sightings_dropped": self.peg_dropped,
            "poorly_determined": self.poorly_determined,
        }


def _solve_once(
    model: CalibrationModel,
    views: list[BoardView],
    X_obs: np.ndarray,
    peg_tips_C: np.ndarray | None,
    x0: np.ndarray | None,
    estimate_oscillator: bool,
    min_views: int,
) -> ArmCalibration:
    """One robust solve over `views` (see `solve`), however well it fits; `X_obs` (V, 4, 4)
    the board's pose in each view from its own corners (`_pnp`)."""
    from scipy.optimize import least_squares

    if len(views) < min_views:
        raise CalibrationError(
            f"{len(views)} views with the board in sight, at least {min_views} needed: "
            "park the car so that the board is in view at the home pose, light it evenly",
            reason="views",
            value=len(views),
            limit=min_views,
        )
    held, free = _held_unknowns(model, views, peg_tips_C, estimate_oscillator)
    x_init = initial_guess(model, views) if x0 is None else np.asarray(x0, dtype=float).copy()

    peg, peg_mean, peg_weight, peg_dropped = _peg_target(peg_tips_C)
    res = _Residuals(model, views, X_obs, x_init, free, peg_mean, peg_weight)
    full, reproj, fun, fun_pose = res.full, res.reproj, res.corners, res.poses
    n_corners = sum(len(i) for i in res.ids)
    ids = res.ids

    # The starting point may be degrees off, where the reprojection errors have local minima:
    # first the board's pose in each view (PnP) against the model's (mm and 10 mrad count
    # alike, robustly: a view's PnP may be off), whose basin is wide; then the corners with a
    # wide robust scale; then with the pixel-level one (a few bad corners do not pull the fit).
    opts = dict(method="trf", x_scale="jac", ftol=1e-12, xtol=1e-12, gtol=1e-12, max_nfev=300)
    sol = least_squares(fun_pose, x_init[free], loss="soft_l1", f_scale=5.0, **opts)
    sol = least_squares(fun, sol.x, loss="soft_l1", f_scale=30.0, **opts)
    sol = least_squares(fun, sol.x, loss="soft_l1", f_scale=LOSS_SCALE_PX, **opts)
    if not sol.success and sol.status <= 0:
        raise CalibrationError(
            f"the solve did not converge ({sol.message}); take views that spread the joints wider",
            reason="converge",
        )
    x = full(sol.x)
    r = reproj(x)
    rms = float(np.sqrt(np.mean(r**2)))
    bounds = np.cumsum([0] + [2 * len(i) for i in ids])
    view_rms = np.array([np.sqrt(np.mean(r[a:b] ** 2)) for a, b in zip(bounds[:-1], bounds[1:], strict=True)])
    sd = _standard_deviations(sol, fun, model.n_params, free)
    peg_res = None
    if peg is not None:
        peg_res = float(np.linalg.norm((model.peg_tip_C(x) - peg_mean)[:2]))  # across the optical axis
    fit = {
        "residual_px": rms,
        "peg_residual_m": peg_res,
        "peg_dropped": peg_dropped,
        "views": len(views),
        "corners": n_corners,
        "held": held,
        "nfev": int(sol.nfev),
        "view_rms_px": view_rms,
    }
    return _as_calibration(model, x, sd, fit)


def _as_calibration(model: CalibrationModel, x: np.ndarray, sd: np.ndarray, fit: dict) -> ArmCalibration:
    """The solved unknowns `x` with their standard deviations `sd` as an ArmCalibration
    (the oscillator's scale from the pulse gain), with the fit's figures `fit`."""
    parts, sds = model.split(x), model.split(sd)
    g = float(parts["pulse_gain"][0])
    return ArmCalibration(
        joint_offsets_rad=parts["joint_offsets_rad"].copy(),
        camera_offset_m=parts["camera_offset_m"].copy(),
        camera_rotation_rad=parts["camera_rotation_rad"].copy(),
        oscillator_scale=1.0 / (1.0 + g),
        half_play_rad=float(parts["half_play_rad"][0]),
        X_BK=model.X_BK(x),
        car_travel_m=parts["car_travel_m"],
        std={
            "joint_offsets_rad": sds["joint_offsets_rad"].copy(),
            "camera_offset_m": sds["camera_offset_m"].copy(),
            "camera_rotation_rad": sds["camera_rotation_rad"].copy(),
            "oscillator_scale": float(sds["pulse_gain"][0]),
            "half_play_rad": float(sds["half_play_rad"][0]),
            "car_travel_m": sds["car_travel_m"][1:].copy(),
        },
        **fit,
    )


class _Residuals:
    """The solve's residuals over the free unknowns `xf` (the held ones at `x_init`): the
    corners' reprojection errors (px), or each view's board pose against its PnP pose
    (10 mrad and 1 mm count alike), each with the peg's mean sighting when there is one
    (weighted by its standard error, or in mm)."""

    def __init__(self, model, views, X_obs, x_init, free, peg_mean, peg_weight):
        self.model, self.X_obs, self.x_init, self.free = model, X_obs, x_init, free
        self.peg_mean, self.peg_weight = peg_mean, peg_weight
        self.stop = np.array([v.stop for v in views])
        self.qm = np.array([v.q_model for v in views])
        self.pu = np.array([v.pulse_us for v in views])
        self.sag = np.array([v.sag_rad for v in views])
        self.side = np.array([v.approach for v in views])
        self.ids = [np.asarray(v.ids, dtype=int) for v in views]
        self.obs = [np.asarray(v.corners_px, dtype=float) for v in views]

    def full(self, xf):
        x = self.x_init.copy()
        x[self.free] = xf
        return x

    def _X_CK(self, x):
        return self.model.X_CK(x, self.stop, self.qm, self.pu, self.sag, self.side)

    def reproj(self, x):
        X_CK = self._X_CK(x)
        out = []
        for k in range(len(self.ids)):
            uv, _ = self.model.project(X_CK[k], self.ids[k])
            out.append((uv - self.obs[k]).ravel())
        return np.concatenate(out)

    def corners(self, xf):
        x = self.full(xf)
        r = self.reproj(x)
        if self.peg_mean is not None:
            r = np.concatenate([r, (self.model.peg_tip_C(x) - self.peg_mean) * self.peg_weight])
        return r

    def poses(self, xf):
        x = self.full(xf)
        X = self._X_CK(x)
        rot = np.array(
            [matrix_to_rotvec(a[:3, :3].T @ b[:3, :3]) for a, b in zip(X, self.X_obs, strict=True)]
        )
        r = np.concatenate([(rot * 100.0).ravel(), ((X[:, :3, 3] - self.X_obs[:, :3, 3]) * 1000.0).ravel()])
        if self.peg_mean is not None:
            r = np.concatenate([r, (self.model.peg_tip_C(x) - self.peg_mean) * 1000.0])
        return r


def _held_unknowns(model: CalibrationModel, views, peg_tips_C, estimate_oscillator: bool):
    """What the views cannot tell (with why, by name) and the mask of the unknowns solved."""
    held = {}
    if len({v.stop for v in views}) < 2:
        held["joint_offsets_rad[0]"] = "one car stop: the yaw offset cannot be told from a turned board"
    if peg_tips_C is None or len(peg_tips_C) == 0:
        held["joint_offsets_rad[3]"] = "no sighting of the peg: the camera's mount absorbs the wrist offset"
    if not estimate_oscillator:
        held["pulse_gain"] = "not estimated"
    free = np.ones(model.n_params, bool)
    if "joint_offsets_rad[0]" in held:
        free[0] = False
    if "joint_offsets_rad[3]" in held:
        free[3] = False
    if "pulse_gain" in held:
        free[_SLICES["pulse_gain"]] = False
    return held, free


def _peg_target(peg_tips_C):
    """The peg's sightings (M, 3) m in C, outliers dropped: (the kept ones, their mean, the
    weight of each axis of the mean (its standard error's inverse, 1/m), how many were
    dropped); (None, None, None, 0) without sightings."""
    if peg_tips_C is None or len(peg_tips_C) == 0:
        return None, None, None, 0
    peg = np.asarray(peg_tips_C, dtype=float)
    keep = peg_inliers(peg)
    peg_dropped = int(np.sum(~keep))
    peg = peg[keep]
    peg_mean = peg.mean(axis=0)
    peg_sigma = np.maximum(peg.std(axis=0, ddof=1) if len(peg) > 1 else PEG_SIGMA_FLOOR_M, PEG_SIGMA_FLOOR_M)
    # the mean of M sightings, weighted by its own standard error
    return peg, peg_mean, np.sqrt(len(peg)) / peg_sigma, peg_dropped


def _standard_deviations(sol, fun, n_params: int, free: np.ndarray) -> np.ndarray:
    """Each unknown's standard deviation from the solve's Jacobian and residual variance
    (0 for a held one, inf where the normal matrix is singular)."""
    J = sol.jac
    dof = max(1, len(sol.fun) - len(sol.x))
    sigma2 = float(np.sum(fun(sol.x) ** 2) / dof)
    try:
        cov = np.linalg.inv(J.T @ J) * sigma2
        sd_free = np.sqrt(np.maximum(np.diag(cov), 0.0))
    except np.linalg.LinAlgError:
        sd_free = np.full(len(sol.x), np.inf)
    sd = np.zeros(n_params)
    sd[free] = sd_free
    return sd


def _pnp(model: CalibrationModel, v: BoardView) -> np.ndarray:
    """The board's pose in the camera (4x4) from one view's corners alone: the planar
    solutions (IPPE, both mirror poses) and the iterative one, the best reprojecting."""
    import cv2

    K = model.K
    obj, img = model.corners_K[v.ids], np.asarray(v.corners_px, dtype=float)
    best, best_err = None, np.inf
    candidates = []
    try:
        n, rvecs, tvecs, _ = cv2.solvePnPGeneric(obj, img, K, None, flags=cv2.SOLVEPNP_IPPE)
        candidates += list(zip(rvecs, tvecs, strict=True))
    except cv2.error:
        pass
    ok, rvec, tvec = cv2.solvePnP(obj, img, K, None)
    if ok:
        candidates.append((rvec, tvec))
    for rvec, tvec in candidates:
        if not (np.all(np.isfinite(rvec)) and np.all(np.isfinite(tvec))) or tvec.ravel()[2] <= 0:
            continue
        X = rotvec_pose(rvec.ravel(), tvec.ravel())
        uv, _ = model.project(X, v.ids)
        err = float(np.sqrt(np.mean((uv - img) ** 2)))
        if err < best_err:
            best, best_err = X, err
    if best is None:
        raise CalibrationError("a view's board pose cannot be found (PnP failed)", reason="views")
    return best


def solve(
    model: CalibrationModel,
    views: list[BoardView],
    peg_tips_C: np.ndarray | None = None,
    x0: np.ndarray | None = None,
    estimate_oscillator: bool = True,
    min_views: int = MIN_VIEWS,
    max_residual_px: float = MAX_RESIDUAL_PX,
    outlier_view_px: float = OUTLIER_VIEW_PX,
) -> ArmCalibration:
    """Estimate the unknowns from `views` and the peg's tip seen in C (M, 3) m, one per
    sighting; `x0` the
    starting point (default: no errors, the board from the first view). Views that fit
    worse than `outlier_view_px` RMS and OUTLIER_VIEW_RATIO times the median view (a joint
    against something, a bad detection) are dropped, the worst first, and the solve rerun,
    as are views whose board pose PnP cannot find; the result lists them. Raises
    CalibrationError when fewer than `min_views` views remain, the solve does not converge
    or its RMS reprojection error exceeds `max_residual_px`."""
    kept, poses, dropped, index = [], [], [], []
    for i, v in enumerate(views):  # a view whose board pose cannot be found at all is dropped
        try:
            poses.append(_pnp(model, v))
        except CalibrationError:
            dropped.append(i)
            continue
        kept.append(v)
        index.append(i)
    views = kept
    while True:
        result = _solve_once(model, views, np.array(poses), peg_tips_C, x0, estimate_oscillator, min_views)
        worst = int(np.argmax(result.view_rms_px))
        limit = max(outlier_view_px, OUTLIER_VIEW_RATIO * float(np.median(result.view_rms_px)))
        if result.view_rms_px[worst] <= limit:
            break
        dropped.append(index.pop(worst))
        views.pop(worst)
        poses.pop(worst)
    result.dropped_views = sorted(dropped)
    sd = result.std
    checks = [
        ("joint_offsets_rad[0]", sd["joint_offsets_rad"][0], WELL_DETERMINED["yaw_rad"]),
        *(
            (f"joint_offsets_rad[{j}]", sd["joint_offsets_rad"][j], WELL_DETERMINED["pitch_rad"])
            for j in (1, 2, 3)
        ),
        *((f"camera_offset_m[{j}]", sd["camera_offset_m"][j], WELL_DETERMINED["camera_m"]) for j in range(3)),
        *(
            (f"camera_rotation_rad[{j}]", sd["camera_rotation_rad"][j], WELL_DETERMINED["camera_rad"])
            for j in range(3)
        ),
    ]
    result.poorly_determined = [name for name, value, bound in checks if value > bound]
    if result.residual_px > max_residual_px:
        raise CalibrationError(
            f"the views fit the model to {result.residual_px:.2f} px RMS (at most {max_residual_px} px): "
            "a loose horn, a board that moved or a wrong intrinsics file; the file was not written",
            reason="residual",
            value=result.residual_px,
            limit=max_residual_px,
        )
    return result


def initial_guess(model: CalibrationModel, views: list[BoardView]) -> np.ndarray:
    """No errors; the board at each stop from its first view there (PnP through the
    model's arm and mount), the car's travel from the difference."""
    import cv2

    K = model.K
    x = np.zeros(model.n_params)
    first: dict[int, np.ndarray] = {}
    for v in views:
        if v.stop in first:
            continue
        ok, rvec, tvec = cv2.solvePnP(model.corners_K[v.ids], np.asarray(v.corners_px), K, None)
        if not ok:
            continue
        X_CK = rotvec_pose(rvec.ravel(), tvec.ravel())
        first[v.stop] = model.kin.fk(np.asarray(v.q_model)) @ model.X_EC @ X_CK
    if 0 not in first:
        raise CalibrationError("the board's pose cannot be found in the first view", reason="views")
    X0 = first[0]
    x[_SLICES["board_rotation_rad"]] = matrix_to_rotvec(X0[:3, :3])
    x[_SLICES["board_position_m"]] = X0[:3, 3]
    for k in range(1, model.stops):
        if k in first:
            x[N_FIXED_PARAMS + k - 1] = X0[0, 3] - first[k][0, 3]
    return x


def choose_poses(
    model: CalibrationModel,
    x_guess: np.ndarray,
    candidates_q: np.ndarray,
    n_views: int,
    stop_travel_m: np.ndarray,
    min_visible: float = 0.7,
    margin_px: float = 30.0,
    depth_range_m: tuple[float, float] = (0.15, 0.6),
) -> list[tuple[int, np.ndarray]]:
    """Pick `n_views` (stop, q) from the candidate poses (M, 4) rad at each stop (the car
    travelled `stop_travel_m` (K,) m, the first 0) that make the unknowns best observable:
    greedy D-optimal design on the reprojection Jacobian at `x_guess` (the board where it
    was first seen, no errors). A candidate counts only where at least `min_visible` of the
    board's corners fall `margin_px` inside the image, within `depth_range_m`."""
    x = np.asarray(x_guess, dtype=float).copy()
    x[N_FIXED_PARAMS:] = np.asarray(stop_travel_m, dtype=float)[1:]
    cand = np.asarray(candidates_q, dtype=float)
    options = [(k, q) for k in range(model.stops) for q in cand]
    stop = np.array([k for k, _ in options])
    qm = np.array([q for _, q in options])
    pu = np.zeros_like(qm)
    uv, z = model.project(model.X_CK(x, stop, qm, pu))
    w, h = model.intr.width, model.intr.height
    inside = (
        (uv[..., 0] > margin_px)
        & (uv[..., 0] < w - margin_px)
        & (uv[..., 1] > margin_px)
        & (uv[..., 1] < h - margin_px)
        & (z > depth_range_m[0])
        & (z < depth_range_m[1])
    )
    ok = inside.mean(axis=1) >= min_visible
    if ok.sum() < n_views:
        raise CalibrationError(
            f"only {int(ok.sum())} candidate poses see the board, {n_views} wanted: park the car "
            "0.2-0.3 m from the board, facing it from the side the camera looks at",
            reason="views",
            value=int(ok.sum()),
            limit=n_views,
        )
    idx = np.flatnonzero(ok)
    # Jacobian rows of each usable option, by central differences on every parameter
    n = model.n_params
    J = np.zeros((len(idx), uv.shape[1] * 2, n))
    for j in range(n):
        step = 1e-6
        xp, xm = x.copy(), x.copy()
        xp[j] += step
        xm[j] -= step
        up, _ = model.project(model.X_CK(xp, stop[idx], qm[idx], pu[idx]))
        um, _ = model.project(model.X_CK(xm, stop[idx], qm[idx], pu[idx]))
        J[:, :, j] = ((up - um) / (2 * step)).reshape(len(idx), -1)
    J *= np.repeat(inside[idx], 2, axis=1)[..., None]
    JtJ = np.einsum("cri,crj->cij", J, J)
    info = np.eye(n) * 1e-6
    chosen: list[int] = []
    for _ in range(n_views):
        gain = np.linalg.slogdet(info[None] + JtJ)[1]
        gain[chosen] = -np.inf
        best = int(np.argmax(gain))
        chosen.append(best)
        info = info + JtJ[best]
    picks = sorted(((int(stop[idx[c]]), qm[idx[c]]) for c in chosen), key=lambda s: s[0])
    return picks


__all__ = [
    "MAX_RESIDUAL_PX",
    "MIN_VIEWS",
    "ArmCalibration",
    "BoardView",
    "CalibrationModel",
    "choose_poses",
    "initial_guess",
    "matrix_to_rotvec",
    "peg_inliers",
    "solve",
]
