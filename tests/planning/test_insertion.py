"""Insertion plans: every limit holds on seeded random holes; infeasible requests say why."""

import dataclasses
import json
import math

import numpy as np
import pytest

from pegbot.planning.exceptions import InfeasiblePlanError
from pegbot.planning.insertion import HoleTarget, InsertionPlanner, InsertionRequest, axis_miss_m
from pegbot.planning.plan_io import load_plan
from pegbot.planning.planner import VerifiedPlanner
from pegbot.planning.servo_frames import ALONG_WEIGHT, ServoQuantizer, ServoState
from pegbot.planning.trajectories import PhaseTrajectory
from tests.conftest import DEMO_PLAN_ARGS, run_pegbot

DEVIATION_TOL_M = 1e-4
N_RANDOM_HOLES = 12


def random_hole(rng):
    """A hole in the documented workspace: 0.22-0.28 m out, 0.02-0.13 m up, yaw -2.0..-1.1, pitch +-0.2."""
    r, z = rng.uniform(0.22, 0.28), rng.uniform(0.02, 0.13)
    yaw, pitch = rng.uniform(-2.0, -1.1), rng.uniform(-0.2, 0.2)
    p = np.array([r * math.cos(yaw), r * math.sin(yaw), z])
    a = np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)])
    return p, a


@pytest.fixture(scope="module")
def verified(params):
    return VerifiedPlanner(params)


def test_random_workspace_plans_hold_every_limit(verified, params, rng):
    kin = verified.planner.kin
    for _ in range(N_RANDOM_HOLES):
        p, a = random_hole(rng)
        vp = verified.plan(p, a)
        report = vp.report
        assert report.passed, report.failures
        for name in ("velocity", "acceleration", "torque"):
            assert report.peak_ratio[name] <= 1.0
        assert np.all(report.joint_limit_margin_rad >= -1e-9)
        assert report.insertion_deviation_m < DEVIATION_TOL_M
        assert report.starts_at_rest and report.ends_at_rest
        # the deepest point is the hole's mouth plus the depth along the axis
        plan = vp.plan
        dwell = next(ph for ph in plan.phases if ph.name == "dwell")
        q_deep = plan.evaluate(dwell.t_start + 0.5 * dwell.traj.duration)
        np.testing.assert_allclose(kin.tool_point(q_deep), p + 0.025 * a, atol=1e-6)
        # phases are back to back
        table = plan.phase_table()
        assert [ph["name"] for ph in table] == ["approach", "insert", "dwell", "retract", "return"]
        for prev, nxt in zip(table, table[1:], strict=False):
            assert nxt["t_start"] == pytest.approx(prev["t_end"])


def test_tool_speed_is_capped_inside_the_hole(verified, params):
    vp = verified.plan([0.0, -0.25, 0.05], [0.0, -1.0, 0.0])
    plan, kin = vp.plan, verified.planner.kin
    insert = next(ph for ph in plan.phases if ph.name == "insert")
    t = np.linspace(insert.t_start, insert.t_end, 2000)
    q, qd = plan.evaluate(t), plan.evaluate(t, 1)
    v_tool = np.linalg.norm(np.einsum("nij,nj->ni", np.array([kin.jacobian(x)[3:] for x in q]), qd), axis=1)
    p = kin.tool_point(q)
    inside = (p - np.array([0.0, -0.25, 0.05])) @ np.array([0.0, -1.0, 0.0]) > 1e-4
    assert v_tool[inside].max() <= 0.03 * (1 + 1e-3)
    assert v_tool[~inside].max() > 0.03  # faster outside the hole


def test_verifier_catches_a_plan_run_too_fast(verified):
    vp = verified.plan([0.0, -0.25, 0.05], [0.0, -1.0, 0.0])
    plan = vp.plan
    k = 2.0
    for ph in plan.phases:
        traj = ph.traj
        ph.traj = PhaseTrajectory(traj.duration / k, lambda t, order, f=traj: f(t * k, order) * k**order)
    t0 = 0.0
    for ph in plan.phases:
        ph.t_start = t0
        t0 = ph.t_end
    report = verified.verifier.verify(plan, check_collisions=False)
    assert not report.passed
    kinds = {f.constraint for f in report.failures}
    assert "acceleration" in kinds
    assert report.peak_ratio["acceleration"] == pytest.approx(0.98 * k * k, rel=1e-3)


def test_axis_that_misses_the_yaw_axis(verified):
    p = np.array([0.0, -0.25, 0.05])
    a = np.array([0.2, -1.0, 0.0]) / np.linalg.norm([0.2, -1.0, 0.0])
    miss = axis_miss_m(p, a)
    assert miss == pytest.approx(0.25 * 0.2 / np.linalg.norm([0.2, -1.0]), rel=1e-12)
    with pytest.raises(InfeasiblePlanError) as info:
        verified.plan(p, a)
    assert info.value.constraint == "axis"
    assert info.value.excess == pytest.approx(miss)


def test_hole_out_of_reach(verified):
    with pytest.raises(InfeasiblePlanError) as info:
        verified.plan([0.0, -0.45, 0.05], [0.0, -1.0, 0.0])
    assert info.value.constraint == "reach"
    # the deepest point (0.475 m out, 0.05 m up, pitch 0) puts the wrist 0.381 m from the
    # shoulder, 0.1106 m beyond l2 + l3
    expect = np.hypot(0.475 - 0.095, 0.05 - 0.023) - 0.2704
    assert info.value.excess == pytest.approx(expect, abs=1e-3)


def test_torque_too_low(params):
    weak_servo = dataclasses.replace(params.servo, supply_voltage_v=4.8, usable_torque_fraction=0.3)
    weak = dataclasses.replace(params, servo=weak_servo)
    planner = InsertionPlanner(weak)
    request = InsertionRequest(HoleTarget.make([0.0, -0.26, 0.05], [0.0, -1.0, 0.0]), params.home_q)
    with pytest.raises(InfeasiblePlanError) as info:
        planner.plan(request)
    e = info.value
    assert e.constraint == "torque"
    assert e.joint in ("shoulder", "elbow")
    assert e.excess > 0
    assert e.phase in ("approach", "insert")
    assert e.t is not None and e.t >= 0


def test_start_outside_limits(verified):
    with pytest.raises(InfeasiblePlanError) as info:
        verified.plan([0.0, -0.25, 0.05], None, [0.5, 1.0, -1.0, 0.0])
    assert info.value.constraint == "joint_limits"


def test_quantisation(verified, params):
    vp = verified.plan([0.0, -0.25, 0.05], [0.0, -1.0, 0.0])
    q = ServoQuantizer(params)
    best = q.frames(vp.plan, best_rounding=True)
    nearest = q.frames(vp.plan, best_rounding=False)
    assert best.t[1] - best.t[0] == pytest.approx(1 / 50)
    assert best.insertion_error_m <= nearest.insertion_error_m + 1e-12
    assert best.insertion_error_m < verified.clearance_m
    # each count is within two counts of the exact one (sag lead included): a count beyond
    # its floor or ceil at most
    sag = q.sag(best.q_planned, vp.plan.evaluate(best.t, 1), vp.plan.evaluate(best.t, 2))
    exact = q.codec.exact_counts(best.q_planned + sag)
    assert np.all(np.abs(best.counts - exact) < 2.0)


def test_each_frame_settles_the_peg_no_worse_than_the_nearest_counts(verified, params):
    """From where the servos stand (their play included), every frame's counts outside the
    hole leave the peg, tip and root, no further from the plan's than the nearest counts
    would (in it, the foreseen path weighs too: test_servo_response)."""
    vp = verified.plan([0.0, -0.25, 0.05], [0.0, -1.0, 0.0])
    quantizer = verified.quantizer
    frames = vp.frames
    plan = vp.plan
    sag = quantizer.sag(frames.q_planned, plan.evaluate(frames.t, 1), plan.evaluate(frames.t, 2))
    tau = quantizer.holding_torque(frames.q_planned)
    exact = quantizer.codec.exact_counts(frames.q_planned + sag)
    L = params.tool.peg_length_m
    kin = quantizer.kin

    def stray(q_planned, q_settled):  # m^2: across the planned axis at tip and root, and along
        u, tip = kin.tool_direction(q_planned), kin.tool_point(q_planned)
        tip_s = kin.tool_point(q_settled)
        root_s = tip_s - L * kin.tool_direction(q_settled)
        out = (ALONG_WEIGHT * ((tip_s - tip) @ u)) ** 2
        for d in (tip_s - tip, root_s - (tip - L * u)):
            out += d @ d - (d @ u) ** 2
        return out

    state = ServoState.at(frames.counts[0])
    for k in range(1, len(frames.t)):
        nearest = quantizer.codec.clip_counts(np.rint(exact[k]))
        q_near = quantizer.settled(nearest, sag[k], tau[k], state)[0][0]
        if not frames.in_hole[k]:
            assert (
                stray(frames.q_planned[k], frames.q_settled[k]) <= stray(frames.q_planned[k], q_near) + 1e-12
            )
        state = state.after(frames.counts[k])


def test_plan_command_json_and_file(tmp_path):
    out = tmp_path / "plan.json"
    plot = tmp_path / "plan.png"
    r = run_pegbot(
        *DEMO_PLAN_ARGS,
        "--json",
        "--out",
        str(out),
        "--plot",
        str(plot),
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    for key in (
        "feasible",
        "duration_s",
        "phases",
        "limits",
        "peak_ratio",
        "insertion_deviation_m",
        "quantisation_error_m",
        "samples",
    ):
        assert key in data
    assert data["feasible"] is True
    # what the plan keeps: the arm's other bodies from the board, the margin it required
    assert data["hole_clearance_m"] == pytest.approx(0.002)
    assert data["margin_m"] > 0 and data["clearance_m"] >= data["margin_m"]
    assert data["peg_stray_m"] + data["margin_m"] <= data["hole_clearance_m"]
    t = np.array(data["samples"]["t"])
    assert np.max(np.diff(t)) <= 0.01 + 1e-12
    assert set(data["samples"]) >= {"t", "q", "qd", "qdd", "tau"}
    assert plot.stat().st_size > 10_000
    samples = load_plan(out)
    assert samples.q.shape == (t.size, 4)


def test_plan_command_infeasible_exit_3():
    r = run_pegbot("plan", "--hole", "0.1", "-0.25", "0.05", "--axis", "0", "-1", "0", "--json", timeout=300)
    assert r.returncode == 3
    data = json.loads(r.stdout)
    assert data["error"] == "infeasible" and data["constraint"] == "axis"
    assert set(data) >= {"message", "constraint", "phase", "t"}


REVERSE_DURATION_REL = 1e-6  # the mirror of a discrete toppra timing against toppra's own


def test_retract_and_return_are_the_insert_and_approach_backwards(params, rng):
    """The dynamics have no velocity-odd term, so the planner mirrors the insertion and the
    approach; planning the retract and the return with toppra instead gives the same
    timings, and every mirrored sample is the forward one at T - t, its velocity negated."""
    mirrored = InsertionPlanner(params)
    assert mirrored.dyn.time_reversible
    planned = InsertionPlanner(params)
    planned.dyn.time_reversible = False
    p, a = random_hole(rng)
    req = InsertionRequest(HoleTarget.make(p, a), params.home_q)
    fast, slow = mirrored.plan(req), planned.plan(req)
    ph_fast = {ph.name: ph for ph in fast.phases}
    ph_slow = {ph.name: ph for ph in slow.phases}
    for back, forward in (("retract", "insert"), ("return", "approach")):
        traj, fwd = ph_fast[back].traj, ph_fast[forward].traj
        assert traj.duration == fwd.duration
        assert traj.duration == pytest.approx(ph_slow[back].traj.duration, rel=REVERSE_DURATION_REL)
        t = np.linspace(0.0, traj.duration, 57)
        q, qd, qdd = traj.states(t)
        np.testing.assert_allclose(q, fwd(traj.duration - t), atol=1e-12)
        np.testing.assert_allclose(qd, -fwd(traj.duration - t, 1), atol=1e-12)
        np.testing.assert_allclose(qdd, fwd(traj.duration - t, 2), atol=1e-12)
        np.testing.assert_allclose(traj(t, 1), qd, atol=1e-12)
        # the same path: the mirrored and the toppra-timed retract pass the same configurations
        q_slow = ph_slow[back].traj(np.linspace(0.0, ph_slow[back].traj.duration, 57))
        np.testing.assert_allclose(q, q_slow, atol=1e-4)
    assert fast.duration == pytest.approx(slow.duration, rel=REVERSE_DURATION_REL)


def test_dynamics_with_damping_are_not_time_reversible(params):
    dyn = InsertionPlanner(params).dyn
    tau = dyn.inverse_dynamics_along
    dyn.inverse_dynamics_along = lambda q, qd, qdd: tau(q, qd, qdd) + 0.01 * np.asarray(qd)
    assert not dyn._time_reversible()
