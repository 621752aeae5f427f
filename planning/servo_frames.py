"""What the servos will really do: a plan sampled at the servo frame rate, turned into
whole PCA9685 counts by the servo codec (pegbot.models.servo_codec), and the tool error
that this quantisation causes. Times in s, angles in rad, tool errors in m; counts only in
the returned frames, at the servo boundary.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from pegbot.models import RobotParams
from pegbot.models.servo_codec import ServoCodec
from pegbot.planning.insertion import CAPPED_BEFORE_MOUTH_M, HoleTarget, Plan
from pegbot.planning.kinematics import ArmKinematics
from pegbot.planning.servo_response import TICK_S, ResponseState, ServoResponse

# floor/ceil of the yaw, and a count more either side of the pitch joints' floor/ceil: the
# three pitch joints' counts together place the tip finer than any one of them
_WIDE = np.array(list(itertools.product((0, 1), (-1, 0, 1, 2), (-1, 0, 1, 2), (-1, 0, 1, 2))))
ALONG_WEIGHT = 0.5  # an error along the tool's axis weighs this much of one across it
PATH_WEIGHT = 10.0  # in the hole, the predicted path's largest stray weighs this much of the settled cost


@dataclass(frozen=True)
class ServoState:
    """Where the servos stand: the counts last sent (4,) and the way each last moved (in
    counts: +1, -1; 0 before any move), which decides the side of its play an unloaded horn
    hangs on."""

    counts: np.ndarray
    direction: np.ndarray

    @classmethod
    def at(cls, counts) -> ServoState:
        """Standing at `counts`, no move known."""
        counts = np.asarray(counts, dtype=float).copy()
        return cls(counts, np.zeros_like(counts))

    def after(self, counts) -> ServoState:
        """The state once `counts` (4,) are sent."""
        counts = np.asarray(counts, dtype=float).copy()
        step = np.sign(counts - self.counts)
        return ServoState(counts, np.where(step != 0, step, self.direction))


@dataclass(frozen=True)
class ServoFrames:
    """A plan as the servos get it: one row per 50 Hz frame."""

    t: np.ndarray  # (N,) s
    q_planned: np.ndarray  # (N, 4) rad
    counts: np.ndarray  # (N, 4) PCA9685 counts sent, joint order
    q_commanded: np.ndarray  # (N, 4) rad the counts stand for
    q_settled: np.ndarray  # (N, 4) rad where the joints come to rest: less the sag, in the play
    tool_error_m: np.ndarray  # (N,) |p_T(q_settled) - p_T(q_planned)|
    on_line: np.ndarray  # (N,) bool: frame inside an insert/retract phase
    needed_counts: np.ndarray  # (N, 4) fractional counts of the plan plus its sag lead, unclamped
    end: ServoState | None = None  # where the servos stand after the last frame
    # (N, T, 4) rad: the joints every TICK_S through each frame as ServoResponse foresees
    # them (T ticks of a frame); None without the arm's dynamics
    q_path: np.ndarray | None = None
    in_hole: np.ndarray | None = None  # (N,) bool: the frames whose counts were chosen by their path

    def path_times(self) -> np.ndarray:
        """(N, T) s: the instants of `q_path`."""
        return path_times(self.t, self.q_path.shape[1])

    @property
    def insertion_error_m(self) -> float:
        """Largest tool error (m) over the frames of the straight insertion and retraction."""
        return float(self.tool_error_m[self.on_line].max()) if self.on_line.any() else 0.0


def path_times(t: np.ndarray, ticks: int) -> np.ndarray:
    """(N, T) s: the `ticks` instants TICK_S apart after each frame time in t (N,) s."""
    return t[:, None] + TICK_S * np.arange(1, ticks + 1)[None, :]


def peg_stray_sq(
    kin: ArmKinematics, peg_length_m: float, q_path: np.ndarray, q_plan: np.ndarray, hole: HoleTarget
) -> np.ndarray:
    """The squared distance (m^2) across the hole's axis of the peg at each instant of
    `q_path` (..., 4), the plan there `q_plan` (broadcast against it), the larger of its
    tip's and its root's: the tip's from the axis (the line through the hole's mouth along
    axis_B), the root's from where the plan puts it plus the planned tip's from the axis
    (the model's tool direction and the line it moves on may differ by the joints'
    offsets: only the peg's turn from the plan is its own). May be a rounding below 0."""
    tips, tips_plan = kin.tool_point(q_path), kin.tool_point(q_plan)
    roots = tips - peg_length_m * kin.tool_direction(q_path)
    roots_plan = tips_plan - peg_length_m * kin.tool_direction(q_plan)
    placed = tips_plan - hole.p_BH  # where the plan puts the tip, from the mouth

    def across(d):
        return np.sum(d * d, axis=-1) - (d @ hole.axis_B) ** 2

    return np.maximum(across(tips - hole.p_BH), across(roots - roots_plan + placed))


class ServoQuantizer:
    """Joint angles -> PCA9685 counts through the servo codec, choosing per frame the counts
    whose settled peg lies nearest the planned one.

    With `dynamics`, each command also leads the plan by the servo's predicted sag: a
    hobby servo's position loop is a stiff spring (robot.toml servo.stiffness_nm_per_rad),
    so holding torque tau costs tau / stiffness of angle; the command adds it back. And
    each horn sits in its play (servo.play_rad) as the simulated servos' does: pressed back
    against the load where gravity loads the joint beyond servo.backlash_hold_nm, else
    behind its last move (`play_offset`)."""

    def __init__(self, params: RobotParams, dynamics=None):
        self.params = params
        self.kin = ArmKinematics.from_params(params)
        self.codec = ServoCodec.from_params(params)
        self.dynamics = dynamics
        self.response = None if dynamics is None else ServoResponse(params, dynamics)
        self.half_play = 0.5 * params.servo.play_rad
        self.hold_nm = params.servo.backlash_hold_nm
        # a count up turns each joint this way (+1 or -1): its servo's mounting
        self._count_sign = self.codec.count_sign

    def counts_to_q(self, counts: np.ndarray) -> np.ndarray:
        """(N, 4) PCA9685 counts -> (N, 4) joint angles (rad)."""
        return self.codec.decode(np.atleast_2d(counts))

    def sag(self, q: np.ndarray, qd: np.ndarray, qdd: np.ndarray) -> np.ndarray:
        """Predicted lag of each servo (rad) behind its command: tau / stiffness."""
        if self.dynamics is None:
            return np.zeros_like(np.atleast_2d(q))
        tau = self.dynamics.inverse_dynamics_along(q, qd, qdd)
        return tau / self.params.servo.stiffness_nm_per_rad

    def holding_torque(self, q: np.ndarray) -> np.ndarray:
        """The torques (N, 4) N m that hold the arm still at q (N, 4); 0 without dynamics."""
        q = np.atleast_2d(np.asarray(q, dtype=float))
        if self.dynamics is None:
            return np.zeros_like(q)
        z = np.zeros_like(q)
        return self.dynamics.inverse_dynamics_along(q, z, z)

    def play_offset(self, tau: np.ndarray, direction: np.ndarray) -> np.ndarray:
        """Where each horn sits in its play from its setpoint (rad), for holding torques
        `tau` (N m) and last moves `direction` (in counts: +1, -1, 0), broadcast together."""
        loaded = np.abs(tau) > self.hold_nm
        return -self.half_play * np.where(loaded, np.sign(tau), direction * self._count_sign)

    def settled(self, counts, sag, tau, state: ServoState | None) -> tuple[np.ndarray, np.ndarray]:
        """Where the joints come to rest (rad) for `counts` (M, 4) sent from `state`, with
        the plan's `sag` (rad) and holding torques `tau` (N m); and each row's directions."""
        counts = np.atleast_2d(counts)
        if state is None:
            direction = np.zeros_like(counts)
        else:
            step = np.sign(counts - state.counts)
            direction = np.where(step != 0, step, state.direction)
        return self.counts_to_q(counts) - sag + self.play_offset(tau, direction), direction

    def _cost(self, q: np.ndarray, q_c: np.ndarray, u=None, tip=None) -> np.ndarray:
        """How far (m^2) the peg at each row of q_c (M, 4) settles from where q (4,) puts it
        (its axis u and tip, when known): across the tool's axis at the tip and at the root,
        and ALONG_WEIGHT of it along."""
        L = self.params.tool.peg_length_m
        u = self.kin.tool_direction(q) if u is None else u
        tip = self.kin.tool_point(q) if tip is None else tip
        tips = self.kin.tool_point(q_c)
        roots = tips - L * self.kin.tool_direction(q_c)
        cost = (ALONG_WEIGHT * ((tips - tip) @ u)) ** 2
        for d in (tips - tip, roots - (tip - L * u)):
            cost = cost + np.sum(d * d, axis=1) - (d @ u) ** 2
        return cost

    def choose(
        self,
        q: np.ndarray,
        sag: np.ndarray,
        tau: np.ndarray,
        state: ServoState | None = None,
        yaw_count: float | None = None,
        step_limit: bool = False,
        u: np.ndarray | None = None,
        tip: np.ndarray | None = None,
    ) -> np.ndarray:
        """The counts (4,) for q (rad) whose settled peg lies nearest q's (`_cost`): the yaw's
        floor or ceil (or `yaw_count`), the pitch joints' floor or ceil or a count beyond
        either. With `step_limit` (a plan's frames), no joint steps from `state` more than
        one count beyond what the nearest counts would. `u`, `tip`: q's tool axis and tip,
        when known."""
        cand = self._candidates(q, sag, state, yaw_count, step_limit)
        q_c, _ = self.settled(cand, sag, tau, state)
        return cand[np.argmin(self._cost(q, q_c, u, tip))]

    def _candidates(self, q, sag, state: ServoState | None, yaw_count=None, step_limit=False) -> np.ndarray:
        """The counts (M, 4) `choose` weighs for q (rad) plus `sag` (rad)."""
        exact = self.codec.exact_counts((q + sag)[None, :])[0]
        cand = np.floor(exact)[None, :] + _WIDE
        if yaw_count is not None:
            cand[:, 0] = yaw_count
        cand = self.codec.clip_counts(cand)  # the clipped repeat a row: the first is kept
        if step_limit and state is not None:
            allowed = 1.0 + np.abs(self.codec.clip_counts(np.rint(exact)) - state.counts)
            keep = np.all(np.abs(cand - state.counts) <= allowed, axis=1)
            cand = cand[keep] if keep.any() else cand
        return cand

    def _path_stray(self, path: np.ndarray, q_planned: np.ndarray, hole: HoleTarget) -> np.ndarray:
        """The largest squared distance (m^2) across the hole's axis of the peg on `path`
        (T, B, 4), for each of the B candidates, the plan at the same instants q_planned
        (T, 4): `peg_stray_sq`."""
        return peg_stray_sq(self.kin, self.params.tool.peg_length_m, path, q_planned[:, None, :], hole).max(
            axis=0
        )

    def in_hole(self, plan: Plan, t: np.ndarray, q: np.ndarray) -> np.ndarray:
        """(N,) bool: the instants t (s) of the insertion's phases (insert, dwell, retract)
        whose planned tip (at q, rad) is in the hole or within CAPPED_BEFORE_MOUTH_M of its mouth."""
        idx = plan.phase_index(t)
        names = np.array([plan.phases[i].name for i in idx])
        depth = (self.kin.tool_point(q) - plan.hole.p_BH) @ plan.hole.axis_B
        return np.isin(names, ("insert", "dwell", "retract")) & (depth >= -CAPPED_BEFORE_MOUTH_M)

    def hold_counts(
        self, q: np.ndarray, sag: np.ndarray, yaw_count: float | None = None, state: ServoState | None = None
    ) -> np.ndarray:
        """The counts (4,) to hold at q (rad, plus the predicted `sag`) from `state`, the
        yaw at `yaw_count` when given (`choose`). For a pose held still, not a plan's frames:
        neighbouring poses may step several counts apart."""
        q = np.asarray(q, dtype=float)
        return self.choose(q, np.asarray(sag, dtype=float), self.holding_torque(q)[0], state, yaw_count)

    def frames(self, plan: Plan, best_rounding: bool = True, start: ServoState | None = None) -> ServoFrames:
        """The plan's 50 Hz frames sent from `start` (unknown: the first frame's counts, no
        move known): with `best_rounding`, each frame's counts chosen (`choose`, a step at a
        time) so that its settled peg lies nearest the planned one; else the nearest counts.
        With the arm's dynamics, the servos' response is followed through every frame
        (`q_path`), and in the hole (`in_hole`) the counts also weigh the peg's foreseen
        path: its largest stray across the hole's axis, PATH_WEIGHT times."""
        rate = self.codec.frame_hz
        n = int(np.floor(plan.duration * rate)) + 1
        t = np.arange(n) / rate
        if t[-1] < plan.duration:
            t = np.append(t, plan.duration)
        q = plan.evaluate(t)
        sag = self.sag(q, plan.evaluate(t, 1), plan.evaluate(t, 2))
        tau = self.holding_torque(q)
        exact = self.codec.exact_counts(q + sag)
        state = start
        counts, q_settled = np.empty_like(q), np.empty_like(q)
        u, tips = self.kin.tool_direction(q), self.kin.tool_point(q)
        foresee = best_rounding and self.response is not None
        ticks = int(round(1.0 / (rate * TICK_S)))
        in_hole = self.in_hole(plan, t, q) if foresee else np.zeros(len(t), dtype=bool)
        q_path = np.empty((len(t), ticks, 4)) if foresee else None
        # where the plan puts the joints at each tick of the frames in the hole, in one call
        q_ticks = plan.evaluate(np.minimum(path_times(t[in_hole], ticks), plan.duration))
        row_of = np.cumsum(in_hole) - 1
        moving: ResponseState | None = None
        if foresee:  # the plan starts at rest: the arm settled on the counts it starts from
            rest = state if state is not None else ServoState.at(self.codec.clip_counts(np.rint(exact[0])))
            q_rest = self.settled(rest.counts, sag[0], tau[0], rest)[0][0]
            moving = self.response.at_rest(q_rest, self.counts_to_q(rest.counts[None, :])[0])
        for k in range(len(t)):
            if not best_rounding:
                c = self.codec.clip_counts(np.rint(exact[k]))
            elif in_hole[k]:
                cand = self._candidates(q[k], sag[k], state, step_limit=True)
                q_c, _ = self.settled(cand, sag[k], tau[k], state)
                paths, ends = self.response.advance(moving.repeat(len(cand)), self.counts_to_q(cand), ticks)
                stray = self._path_stray(paths, q_ticks[row_of[k]], plan.hole)
                best = int(np.argmin(self._cost(q[k], q_c, u[k], tips[k]) + PATH_WEIGHT * stray))
                c, moving, q_path[k] = cand[best], ends.row(best), paths[:, best]
            else:
                c = self.choose(q[k], sag[k], tau[k], state, step_limit=True, u=u[k], tip=tips[k])
            q_settled[k] = self.settled(c, sag[k], tau[k], state)[0][0]
            if foresee and not in_hole[k]:
                path, moving = self.response.advance(moving, self.counts_to_q(c[None, :]), ticks)
                q_path[k] = path[:, 0]
            state = (ServoState.at(c) if state is None else state).after(c)
            counts[k] = c
        q_c = self.counts_to_q(counts)
        err = np.linalg.norm(self.kin.tool_point(q_settled) - self.kin.tool_point(q), axis=1)
        idx = plan.phase_index(t)
        on_line = np.array([plan.phases[i].line is not None for i in idx])
        needed = self.codec.exact_counts(q + sag, clip_pulse=False)
        return ServoFrames(t, q, counts, q_c, q_settled, err, on_line, needed, state, q_path, in_hole)
