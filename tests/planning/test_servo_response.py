"""The servos' response the frames foresee, against the simulated station's (Drake's plant
with its PD servo actuators, an independent integration), and what it buys in the hole."""

from dataclasses import replace

import numpy as np
import pytest

from pegbot.models.scenario import Flaws, Scenario, TargetPlacement
from pegbot.planning.planner import VerifiedPlanner
from pegbot.planning.servo_response import TICK_S
from pegbot.robot_io.sim import ports
from pegbot.robot_io.sim.simulated import build_sim_diagram, make_simulator

# a two-count step (15 mrad), tick by tick: the shoulder's reaction to the elbow's step
# differs most (3.1 mrad)
STEP_TOL_RAD = 3.5e-3
PATH_MEDIAN_TOL_M = 5e-5  # the peg's foreseen path in the hole, across its axis
PATH_MAX_TOL_M = 2.5e-4  # past the mouth (the 10 mm before it carry the approach's lag: 0.7 mm)


@pytest.fixture(scope="module")
def played(params):
    """A verified plan to a hole 0.22 m out, 0.175 m high, its frames played on the
    simulated servos with robot.toml's play from t = 0, the joints read every tick."""
    planner = VerifiedPlanner(params)
    flaws = replace(Flaws.ideal(), servo_backlash_rad=params.servo.play_rad)
    scenario = Scenario(target=TargetPlacement(x=0.0, lateral=0.22, height=0.175, yaw=0.0), flaws=flaws)
    station = build_sim_diagram(params, scenario, camera=False)
    simulator, context = make_simulator(station)
    X_BH = np.linalg.inv(station.X_WB(context)) @ scenario.X_WH()
    vp = planner.plan(X_BH[:3, 3], X_BH[:3, 2])
    frames, port = vp.frames, station.port(ports.SERVO_COUNTS)
    ticks = frames.q_path.shape[1]
    q_true = np.full_like(frames.q_path, np.nan)
    for k, t in enumerate(frames.t):
        port.FixValue(context, frames.counts[k])
        t_next = frames.t[k + 1] if k + 1 < len(frames.t) else t + ticks * TICK_S
        for i in range(min(ticks, round((t_next - t) / TICK_S))):  # absolute instants
            simulator.AdvanceTo(t + (i + 1) * TICK_S)
            q_true[k, i] = station.true_arm_q(context)
    return planner, vp, q_true


def test_a_count_step_is_followed_as_the_simulated_servo_follows_it(params):
    """Each joint stepped two counts alone from rest: the foreseen joints tick by tick."""
    planner = VerifiedPlanner(params)
    response, codec = planner.quantizer.response, planner.quantizer.codec
    flaws = replace(Flaws.ideal(), servo_backlash_rad=params.servo.play_rad)
    scenario = Scenario(target=TargetPlacement(0.0, 0.22, 0.175, 0.0), flaws=flaws)
    station = build_sim_diagram(params, scenario, camera=False)
    simulator, context = make_simulator(station)
    port = station.port(ports.SERVO_COUNTS)
    c0 = codec.encode(params.home_q)
    port.FixValue(context, c0)
    t = 0.4
    simulator.AdvanceTo(t)
    for j in range(4):
        c1 = c0.copy()
        c1[j] += 2
        rest = response.at_rest(station.true_arm_q(context), codec.decode(c0[None, :])[0])
        foreseen, _ = response.advance(rest, codec.decode(c1[None, :]), 15)
        port.FixValue(context, c1)
        true = []
        for i in range(15):
            simulator.AdvanceTo(t + (i + 1) * TICK_S)
            true.append(station.true_arm_q(context))
        assert np.abs(np.array(true) - foreseen[:, 0]).max() <= STEP_TOL_RAD, j
        step = abs(codec.decode(c1[None, :])[0, j] - codec.decode(c0[None, :])[0, j])
        assert abs(true[-1][j] - rest.q[0, j]) > 0.5 * step  # it moved: the play takes at most a third
        port.FixValue(context, c0)
        t += 0.36
        simulator.AdvanceTo(t)


def test_the_foreseen_path_in_the_hole_is_the_executed_one(played):
    planner, vp, q_true = played
    frames, axis = vp.frames, vp.plan.hole.axis_B
    kin = planner.quantizer.kin
    rows = np.flatnonzero(frames.in_hole)
    assert rows.size > 10 and np.isfinite(q_true[rows]).all()
    d = kin.tool_point(q_true[rows]) - kin.tool_point(frames.q_path[rows])
    across = np.linalg.norm(np.cross(d, axis), axis=-1)
    depth = (kin.tool_point(frames.q_planned[rows]) - vp.plan.hole.p_BH) @ axis
    assert np.median(across) <= PATH_MEDIAN_TOL_M
    assert across[depth >= 0.0].max() <= PATH_MAX_TOL_M


def test_in_the_hole_the_executed_peg_stays_within_what_was_verified(played):
    """The executed tip, every tick in the hole, strays from the plan no more than the
    verified foreseen path plus the margin (and so within the clearance)."""
    planner, vp, q_true = played
    frames, axis, kin = vp.frames, vp.plan.hole.axis_B, planner.quantizer.kin
    rows = np.flatnonzero(frames.in_hole)
    t = np.minimum(frames.path_times()[rows], vp.plan.duration)
    d = kin.tool_point(q_true[rows]) - kin.tool_point(vp.plan.evaluate(t))
    executed = np.linalg.norm(np.cross(d, axis), axis=-1).max()
    assert vp.execution.path_stray_m is not None
    assert executed <= vp.execution.path_stray_m + vp.execution.margin_m <= planner.clearance_m


KERNEL_TOL_RAD = 1e-12  # the compiled ticks against the dense solve, same arithmetic in another order


def reference_advance(response, state, goal, ticks):
    """The servos' response stepped as the model's docstring says, with a dense solve of
    every candidate's step and its saturated joints found pass by pass: what the compiled
    kernel must reproduce."""
    q, v, sp, horn, hr = (x.copy() for x in state._fields())
    goal = np.broadcast_to(np.asarray(goal, dtype=float), q.shape)
    q0 = q[0].copy()
    M, hold, gradient = response.linearised(q0)
    M = M / TICK_S
    implicit = response.kp * TICK_S + response.kd
    pressed, p = np.abs(hold) > response.hold_nm, response.half_play
    path = np.empty((ticks,) + q.shape)
    for k in range(ticks):
        base = v @ M.T - hold - (q - q0) @ gradient.T
        spring = response.kp * (horn - q) + response.kd * hr
        sign = np.zeros_like(q)
        for _ in range(4):
            free = sign == 0
            A = M[None] + (free * implicit)[:, :, None] * np.eye(4)[None]
            rhs = base + np.where(free, spring, sign * response.stall_nm)
            v_new = np.linalg.solve(A, rhs[..., None])[..., 0]
            tau = response.kp * (horn - q - TICK_S * v_new) + response.kd * (hr - v_new)
            over = free & (np.abs(tau) > response.stall_nm)
            if not over.any():
                break
            sign = np.where(over, np.sign(tau), sign)
        v, q = v_new, q + TICK_S * v_new
        sp = sp + np.clip(goal - sp, -response.slew_rad, response.slew_rad)
        new = (
            np.where(pressed, np.where(hold > 0, sp - p, sp + p), np.clip(horn, sp - p, sp + p))
            if p > 0
            else sp
        )
        hr, horn = (new - horn) / TICK_S, new
        path[k] = q
    return path, (q, v, sp, horn, hr)


@pytest.mark.parametrize("play", [True, False])
def test_the_compiled_ticks_are_the_dense_solves(params, play):
    """Seeded candidates from a moving state, steps of 0 to 40 counts (the large ones
    saturate the loops for several ticks): every joint, every tick, and the end state as
    the dense reference steps them."""
    from pegbot.planning.servo_response import ResponseState, ServoResponse

    if not play:
        params = replace(params, servo=replace(params.servo, play_rad=0.0))
    planner = VerifiedPlanner(params)
    response = ServoResponse(params, planner.dynamics)
    rng = np.random.default_rng(11)
    for trial in range(6):
        q = params.home_q + rng.uniform(-0.3, 0.3, 4)
        rest = response.at_rest(q, q + rng.uniform(-0.01, 0.01, 4))
        moving, _ = response.advance(rest, q + rng.uniform(-0.05, 0.05, 4), 7)
        start = ResponseState(
            moving[-1], rng.uniform(-0.5, 0.5, (1, 4)), rest.setpoint, rest.horn, rest.horn_rate
        ).repeat(24)
        goal = start.setpoint + rng.integers(-40, 41, (24, 4)) * 7.5e-3 * rng.uniform(0, 1, (24, 1))
        path, end = response.advance(start, goal, 10)
        ref_path, ref_end = reference_advance(response, start, goal, 10)
        assert np.abs(path - ref_path).max() <= KERNEL_TOL_RAD, trial
        for got, want in zip(end._fields(), ref_end, strict=True):
            assert np.abs(got - want).max() <= KERNEL_TOL_RAD / TICK_S, trial
    saturating = np.abs(goal - start.setpoint).max() > 0.1
    assert saturating  # the draw holds steps that saturate
