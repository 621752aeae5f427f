"""`pegbot calibrate arm`: the arm's kinematic and hand-eye calibration, run through the
station interface (the simulated robot or the real one alike).

The car stands in front of a ChArUco board (`models/data/charuco.toml`). From the home
pose the board is found; candidate poses around home that keep the arm clear of the
board and the car, within the joint limits and the torque budget, are scored on how much
they tell about the unknowns (`planning.calibration.choose_poses`); the arm visits the
chosen ones at no more than the plan's speed limits (the yaw joint always approached from
one side, so that its play sits where gravity would press it), the car drives `travel_m` along its path
halfway, and each view gives the board's corners and the peg's place in the image.
The peg is fitted (`perception.peg.camera_offset_from_peg`) through the model's camera
mount, then through each solve's, until its tip settles; where the solve cannot make it
agree with the board's views, it is left out and the wrist offset held.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pegbot.arm_motion import move_arm
from pegbot.models import RobotParams
from pegbot.models.board import load_board
from pegbot.models.calibration import arm_overlay
from pegbot.models.charuco import X_HK, CharucoSpec
from pegbot.perception.charuco import CharucoFinder
from pegbot.perception.peg import camera_offset_from_peg, observe_peg
from pegbot.planning.calibration import (
    BoardView,
    CalibrationModel,
    choose_poses,
    initial_guess,
    peg_inliers,
    solve,
)
from pegbot.planning.collisions import CollisionChecker
from pegbot.planning.dynamics import ArmDynamics
from pegbot.planning.exceptions import CalibrationError

APPROACH_RAD = 0.03  # every joint comes to each pose from this far on one side
# poses keep this far inside the joint limits (rad): an uncalibrated joint may be half a
# spline tooth (7.2 deg) off, and a joint against its stop is not where its servo says
LIMIT_MARGIN_RAD = 0.13
# where the arm looks for the board (rad, added to home): home, then a little up, down and
# to either side, then further (the pitch joints' offsets may add up to some 20 deg)
FIND_BOARD_RAD = [np.zeros(4)] + [
    np.array(d, dtype=float)
    for d in (
        [0.1, 0, 0, 0],
        [-0.1, 0, 0, 0],
        [0, 0, 0, 0.1],
        [0, 0, 0, -0.1],
        [0.1, 0, 0, 0.1],
        [-0.1, 0, 0, 0.1],
        [0.1, 0, 0, -0.1],
        [-0.1, 0, 0, -0.1],
        [0, 0, 0, -0.2],
        [0, 0, 0, 0.2],
        [0, 0, 0, -0.3],
        [0, 0, 0, 0.3],
        [0.15, 0, 0, -0.2],
        [-0.15, 0, 0, -0.2],
        [0.15, 0, 0, 0.2],
        [-0.15, 0, 0, 0.2],
        [0.2, 0, 0, 0],
        [-0.2, 0, 0, 0],
    )
]
PEG_ROUNDS = 5  # the peg refitted through each solve's mount at most this often
PEG_SETTLED_M = 2e-5  # ... until its tip moves less than this (m)
PEG_MAX_RESIDUAL_M = 5e-4  # a peg further than this from the solve's (m): its sightings are dropped


@dataclass(frozen=True)
class ArmCalibrationConfig:
    """Views (count), the car's travel between its two stops (m), candidate poses (count)
    drawn around home within `spread_rad` (4,) rad per joint, the settling time before a
    view (s), the clearance a pose keeps from the board and the car (m), the seed."""

    views: int = 20
    travel_m: float = 0.08
    candidates: int = 300
    spread_rad: tuple[float, float, float, float] = (0.30, 0.30, 0.40, 0.40)
    settle_s: float = 0.4
    clearance_m: float = 0.015  # (the collision checker looks no further than 0.02 m)
    estimate_oscillator: bool = True
    seed: int = 0


@dataclass
class ArmCalibrationRun:
    """The result, the overlay that applies it to the model, and what was seen."""

    result: object
    overlay: dict
    views: list = field(default_factory=list)
    peg_sightings: int = 0
    sim_time_s: float = 0.0
    peg_tips_C: np.ndarray | None = None


def calibration_model(params: RobotParams, spec: CharucoSpec, stops: int = 2) -> CalibrationModel:
    """The measurement model for `params`' arm, mount, intrinsics and servos."""
    from pegbot.planning.kinematics import ArmKinematics

    i = params.camera.intrinsics
    ox, oy = params.tool.p_ET
    return CalibrationModel(
        ArmKinematics.from_params(params),
        params.camera.X_EC,
        i,
        spec.corners_K(),
        np.array([c.us_per_rad for c in params.calibrations]),
        np.array([ox, oy, 0.0]),
        stops,
    )


def candidate_poses(params: RobotParams, dyn, checker, config: ArmCalibrationConfig, centre=None, scale=1.0):
    """Poses (M, 4) rad around `centre` (default home) within `scale` times the spread,
    `LIMIT_MARGIN_RAD` inside the joint limits, under the torque budget (the arm held still,
    `dyn` an ArmDynamics) and at least `clearance_m` from the board and the car (`checker`, a
    CollisionChecker with the board placed)."""
    rng = np.random.default_rng(config.seed)
    lo, hi = params.limits.lower, params.limits.upper
    centre = params.home_q if centre is None else np.asarray(centre, dtype=float)
    q = centre + scale * rng.uniform(-1, 1, (config.candidates * 3, 4)) * np.asarray(config.spread_rad)
    q = q[np.all((q >= lo + LIMIT_MARGIN_RAD) & (q <= hi - LIMIT_MARGIN_RAD), axis=1)]
    tau_max = params.torque_limits()
    q = np.array([x for x in q if np.all(np.abs(dyn.gravity_torque(x)) <= tau_max)]).reshape(-1, 4)
    keep = [x for x in q if checker.min_distance(x)[0] >= config.clearance_m]
    return np.array(keep[: config.candidates]).reshape(-1, 4)


CANDIDATE_SPREADS = (1.0, 0.6, 0.35)  # the candidates' spread around the found view, widest first


def calibrate_arm(
    station, params: RobotParams, spec: CharucoSpec, config: ArmCalibrationConfig | None = None, log=None
) -> ArmCalibrationRun:
    """Run the whole procedure on `station` (the car already parked in front of the board)
    and solve. Raises CalibrationError (no board at home, too few views, a bad fit)."""
    config = config or ArmCalibrationConfig()
    finder = CharucoFinder(spec)
    model = calibration_model(params, spec)
    dyn = ArmDynamics(params)
    t0 = station.time()

    def note(event, **data):
        if log is not None:
            log.write(event, **data)

    def capture(stop, side=None):
        return _capture(station, params, finder, stop, dyn, side)

    view0 = _find_and_centre_board(station, params, model, config, capture)
    picks = _choose_views(params, spec, model, dyn, config, view0, note)
    views, pegs = _visit_views(station, params, dyn, config, picks, capture, note)
    result, tips = _solve_with_peg(params, model, views, pegs, config, note)
    note("calibration_result", **result.to_json())
    overlay = arm_overlay(
        params,
        result.joint_offsets_rad,
        result.camera_offset_m,
        result.camera_rotation_rad,
        result.oscillator_scale,
        play_rad=result.play_rad,
    )
    return ArmCalibrationRun(result, overlay, views, len(tips), station.time() - t0, tips)


def _find_and_centre_board(station, params: RobotParams, model, config, capture) -> BoardView:
    """The board found from home or around it (an uncalibrated arm may look past it), then
    the camera turned until the board sits in the image's middle. Returns that view."""
    first = None
    for dq in FIND_BOARD_RAD:
        move_arm(station, params, params.home_q + dq, settle_s=config.settle_s)
        first = capture(0)
        if first is not None:
            break
    if first is None:
        raise CalibrationError(
            "the ChArUco board is not in view from the home pose or around it: park the car with "
            "the board 0.2-0.3 m to the side the camera looks at",
            reason="views",
            value=0,
            limit=1,
        )
    view0, _ = first
    for _ in range(CENTRE_ROUNDS):
        dq = centring_step(model, view0)
        if np.max(np.abs(dq)) < 0.01:
            break
        move_arm(station, params, view0.q_model + dq, settle_s=config.settle_s)
        seen = capture(0)
        if seen is None:
            break
        view0 = seen[0]
    return view0


def _choose_views(params: RobotParams, spec: CharucoSpec, model, dyn, config, view0: BoardView, note):
    """The (stop, pose) pairs to visit: candidates around where the board was found (closer
    around it when few poses there see it), chosen by what they tell about the unknowns."""
    x_guess = initial_guess(model, [view0])
    checker = CollisionChecker(params, load_board())
    checker.set_pose_in_B(model.X_BK(x_guess) @ np.linalg.inv(X_HK(spec)))
    stops = np.array([0.0, config.travel_m])
    *wider, closest = CANDIDATE_SPREADS
    for scale in wider:
        candidates = candidate_poses(params, dyn, checker, config, centre=view0.q_model, scale=scale)
        note("calibration_candidates", count=len(candidates), spread_scale=scale)
        try:
            return choose_poses(model, x_guess, candidates, config.views, stops)
        except CalibrationError:
            pass
    candidates = candidate_poses(params, dyn, checker, config, centre=view0.q_model, scale=closest)
    note("calibration_candidates", count=len(candidates), spread_scale=closest)
    return choose_poses(model, x_guess, candidates, config.views, stops)


def _visit_views(station, params: RobotParams, dyn, config, picks, capture, note):
    """Each chosen pose visited at the speed limits, each joint from the side gravity
    presses it to (the yaw from alternate sides), the car driven between stops; the board's
    views and the peg's sightings taken there. Ends at home."""
    views, pegs = [], []
    stop_now = 0
    for n, (stop, q_view) in enumerate(picks):
        if stop != stop_now:
            move_arm(station, params, params.home_q, settle_s=0.1)
            _drive(station, params, config.travel_m * (stop - stop_now))
            stop_now = stop
        side = approach_sides(dyn, q_view, yaw_side=1.0 if n % 2 == 0 else -1.0)
        move_arm(station, params, q_view - side * APPROACH_RAD, settle_s=0.0)
        q = move_arm(station, params, q_view, settle_s=config.settle_s)
        seen = capture(stop, side)
        if seen is None:
            note("calibration_view", stop=stop, q=q, corners=0)
            continue
        view, peg = seen
        views.append(view)
        if peg is not None:
            pegs.append(peg)
        note("calibration_view", stop=stop, q=q, corners=len(view.ids))
    move_arm(station, params, params.home_q, settle_s=0.1)
    return views, pegs


def _solve_with_peg(params: RobotParams, model, views, pegs, config, note):
    """The board alone sees the wrist offset and the mount only together: solve without the
    peg (the wrist held), then find the wrist offsets whose mounts put the peg where it is
    seen (`wrist_candidates`), then solve with the peg from each, refitting it through each
    solve's mount until it settles, and keep the solve that fits the views best. Returns
    the result and the peg tips used (m, in C)."""
    result = solve(model, views, None, estimate_oscillator=config.estimate_oscillator)
    peg_fit = _PegFit(params, pegs)
    if not pegs:
        return result, np.zeros((0, 3))
    tried = [
        _peg_rounds(model, views, peg_fit, x0, config)
        for x0 in wrist_candidates(model, model.pack(result), peg_fit)
    ]
    if len(tried) > 1:
        note(
            "calibration_wrist",
            candidates_rad=[float(r.joint_offsets_rad[3]) for r, _ in tried],
            residual_px=[r.residual_px for r, _ in tried],
            peg_residual_m=[r.peg_residual_m for r, _ in tried],
        )
    fits = [(r, tips) for r, tips in tried if r.peg_residual_m <= PEG_MAX_RESIDUAL_M]
    if fits:
        return min(fits, key=lambda rt: rt[0].residual_px)
    note("calibration_peg_dropped", residual_m=min(r.peg_residual_m for r, _ in tried))
    result.held["joint_offsets_rad[3]"] = (
        "the peg's sightings disagree with the board's views: the camera's mount absorbs the wrist offset"
    )
    return result, np.zeros((0, 3))


def _peg_rounds(model, views, peg_fit, x0: np.ndarray, config):
    """The solve with the peg from `x0`, the peg refitted through each solve's mount until
    its tip moves less than PEG_SETTLED_M (at most PEG_ROUNDS): (the result, the tips, m in C)."""
    X_ref = model.X_EC_true(x0)
    tips = np.zeros((0, 3))
    for _ in range(PEG_ROUNDS):
        new = peg_fit.tips(X_ref)
        trial = solve(model, views, new, x0=x0, estimate_oscillator=config.estimate_oscillator)
        x0 = model.pack(trial)
        X_ref = model.X_EC_true(x0)
        moved = np.max(np.abs(np.median(new, axis=0) - np.median(tips, axis=0))) if len(tips) else np.inf
        tips, peg_result = new, trial
        if moved < PEG_SETTLED_M:
            break
    return peg_result, tips


WRIST_SEARCH_RAD = np.radians(np.arange(-10.0, 10.5, 0.5))  # wrist offsets tried (rad)


CENTRE_ROUNDS = 3
CENTRE_STEP_MAX_RAD = 0.2


def centring_step(model: CalibrationModel, view: BoardView) -> np.ndarray:
    """The yaw and wrist turn (4,) rad that brings the seen corners' centre to the image's
    centre: the corners' centre in C (from the view's own PnP), and the model's image
    Jacobian of that point in B with respect to q1 and q4, at most CENTRE_STEP_MAX_RAD."""
    from pegbot.planning.calibration import _pnp

    X_CK = _pnp(model, view)
    p_C = X_CK[:3, :3] @ model.corners_K[view.ids].mean(axis=0) + X_CK[:3, 3]
    X_BC = model.kin.fk(view.q_model) @ model.X_EC
    p_B = X_BC[:3, :3] @ p_C + X_BC[:3, 3]
    i = model.intr

    def uv(q):
        X = np.linalg.inv(model.kin.fk(q) @ model.X_EC)
        p = X[:3, :3] @ p_B + X[:3, 3]
        return i.project(p)

    u0 = uv(view.q_model)
    J = np.zeros((2, 2))
    for col, j in enumerate((0, 3)):
        dq = np.zeros(4)
        dq[j] = 1e-4
        J[:, col] = (uv(view.q_model + dq) - u0) / 1e-4
    step = np.linalg.lstsq(J, np.array([i.cx, i.cy]) - u0, rcond=None)[0]
    out = np.zeros(4)
    out[[0, 3]] = np.clip(step, -CENTRE_STEP_MAX_RAD, CENTRE_STEP_MAX_RAD)
    return out


WRIST_CANDIDATE_M = 1e-3  # a wrist offset whose peg mismatch is below this (m) is solved from


def wrist_candidates(model: CalibrationModel, x_board: np.ndarray, peg_fit) -> list[np.ndarray]:
    """From a board-only solution (the wrist offset held at 0, the mount absorbing it), the
    parameters with each wrist offset h that makes the peg appear where its mount predicts,
    the best first: every h gives a mount with the same views of the board
    (`CalibrationModel.wrist_turned`), through which the peg is fitted; the peg's mismatch
    across the optical axis is least at the true h (a 1-D search over WRIST_SEARCH_RAD, then
    each local minimum's parabola vertex). The peg's fit may jump between two mounts, and
    leave a second dip beside the true one: every minimum under WRIST_CANDIDATE_M (and
    always the least) is a candidate, for the solve with the peg to decide."""
    p_E = np.append(model.p_E_tip, 1.0)

    def mismatch(h):
        X = model.X_EC_true(model.wrist_turned(x_board, h))
        tips = peg_fit.tips(X)
        seen = tips[peg_inliers(tips)].mean(axis=0)
        predicted = (np.linalg.inv(X) @ p_E)[:3]
        return float(np.linalg.norm((seen - predicted)[:2]))

    cost = np.array([mismatch(h) for h in WRIST_SEARCH_RAD])
    step = WRIST_SEARCH_RAD[1] - WRIST_SEARCH_RAD[0]
    minima = [k for k in range(1, len(cost) - 1) if cost[k] <= cost[k - 1] and cost[k] <= cost[k + 1]]
    best = int(np.clip(np.argmin(cost), 1, len(cost) - 2))
    ks = sorted({best, *(k for k in minima if cost[k] < WRIST_CANDIDATE_M)}, key=lambda k: cost[k])
    out = []
    for k in ks:
        c0, c1, c2 = cost[k - 1 : k + 2]
        curv = c0 - 2 * c1 + c2
        h = WRIST_SEARCH_RAD[k] + (0.5 * step * (c0 - c2) / curv if curv > 0 else 0.0)
        out.append(model.wrist_turned(x_board, h))
    return out


def approach_sides(dyn, q: np.ndarray, yaw_side: float = 1.0) -> np.ndarray:
    """The side (4,) each joint comes to `q` from: +1 from below where the arm's weight
    loads its servo forward (holding torque >= 0), -1 from above: the horn then rests on the
    same side of its play whether gravity presses it or not. The yaw, which gravity does not
    load, comes from `yaw_side`: views from both sides measure the play."""
    side = np.where(dyn.gravity_torque(q) >= 0.0, 1.0, -1.0)
    side[0] = yaw_side
    return side


def _capture(station, params: RobotParams, finder: CharucoFinder, stop: int, dyn=None, side=None):
    """The board's corners and the peg (a PegView, or None) at the current pose, or None if
    the board is not seen."""
    frame = station.read_frame()
    if frame is None:
        return None
    seen = finder.find(frame.color)
    if seen is None:
        return None
    echo = station.command_echo()
    q_model, pulse = echo.q, echo.raw * params.pca9685.tick_s * 1e6
    peg = observe_peg(frame.color, frame.depth_m, params.camera.intrinsics)
    sag = np.zeros(4) if dyn is None else joint_sag(dyn, params, q_model)
    side = np.ones(4) if side is None else side
    return BoardView(stop, q_model, pulse, seen.ids, seen.corners_px, sag, side), peg


def joint_sag(dyn, params: RobotParams, q: np.ndarray) -> np.ndarray:
    """How far (rad) the arm's weight bends each joint from its setpoint q: the generalized
    gravity force over the servo's stiffness (the servo pushes back by k per rad)."""
    return -dyn.gravity_torque(q) / params.servo.stiffness_nm_per_rad


def _drive(station, params: RobotParams, distance_m: float) -> None:
    """Drive the car `distance_m` along its path (m) at the search speed, then stop and settle;
    the distance travelled is not trusted (the tracks slip): the solve estimates it."""
    v = params.base_control.search_speed_m_s * 0.5
    station.command_base(np.sign(distance_m) * v)
    station.wait(abs(distance_m) / v)
    station.command_base(0.0)
    station.wait(4 * params.motors.time_constant_s)


class _PegFit:
    """The peg's tip in C from each view's PegView, through a given camera mount."""

    def __init__(self, params: RobotParams, peg_views: list):
        tool = params.tool
        self.params = params
        self.peg_views = peg_views
        self.p_E = np.array([tool.p_ET[0], tool.p_ET[1], 0.0, 1.0])

    def tips(self, X_EC_ref: np.ndarray) -> np.ndarray:
        intr, tool = self.params.camera.intrinsics, self.params.tool
        out = []
        for view in self.peg_views:
            o = camera_offset_from_peg(view, X_EC_ref, intr, tool.peg_radius_m, tool.p_ET, tool.peg_length_m)
            X = X_EC_ref.copy()
            X[:3, 3] += X_EC_ref[:3, :3] @ o
            out.append((np.linalg.inv(X) @ self.p_E)[:3])
        return np.array(out).reshape(-1, 3)


# where the procedure wants the board (README): beside the arm's yaw axis, 0.25 m to the
# side the camera looks at, its centre 0.15 m above the floor, facing the path squarely
CALIBRATION_BOARD = {"x": 0.0, "lateral": 0.25, "height": 0.15, "yaw": 0.0}


def sim_calibration_scenario(scenario):
    """The scenario's robot (its errors and flaws) parked in front of the board: a ChArUco
    board in the simulator, where `CALIBRATION_BOARD` puts it."""
    from dataclasses import replace

    from pegbot.models.scenario import TargetPlacement

    return replace(scenario, target=TargetPlacement(**CALIBRATION_BOARD, present=True))


__all__ = [
    "ArmCalibrationConfig",
    "ArmCalibrationRun",
    "calibrate_arm",
    "calibration_model",
    "candidate_poses",
    "sim_calibration_scenario",
]
