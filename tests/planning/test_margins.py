"""Plans keep the servos' step-jolt margin where their frames settle: the peg from the hole's
wall, the arm's other bodies from the board."""

from dataclasses import replace

import numpy as np
import pytest

from pegbot.planning.collisions import CollisionChecker
from pegbot.planning.exceptions import InfeasiblePlanError
from pegbot.planning.insertion import HoleTarget
from pegbot.planning.planner import DEPTH_STEP_M, MIN_DEPTH_SHARE, VerifiedPlanner
from pegbot.planning.verification import INSERTION, Failure

HOLE_B = [0.0, -0.25, 0.05]
AXIS_B = [0.0, -1.0, 0.0]


def with_margin(params, margin_m):
    return replace(params, servo=replace(params.servo, step_jolt_m=margin_m))


@pytest.fixture(scope="module")
def planner(params):
    return VerifiedPlanner(params)


def settled_stray_m(planner, vp) -> float:
    """Independently: the largest distance of the peg (tip and root) across the insert and
    retract lines from the planned one, settled, on the frames outside the hole; in it, on
    the foreseen path (2 ms apart), the tip's from the hole's axis and the root's from the
    planned root plus the planned tip's from the axis (m)."""
    kin, L = planner.quantizer.kin, planner.params.tool.peg_length_m

    def peg(q):
        tip = kin.tool_point(q)
        return tip, tip - L * kin.tool_direction(q)

    phase = vp.plan.phase_index(vp.frames.t)
    stray = 0.0
    for i, ph in enumerate(vp.plan.phases):
        if ph.line is None:
            continue
        m = (phase == i) & ~vp.frames.in_hole
        d = ph.line[1]
        for a, b in zip(peg(vp.frames.q_settled[m]), peg(vp.frames.q_planned[m]), strict=True):
            stray = max(stray, float(np.max(np.linalg.norm(np.cross(a - b, d), axis=1), initial=0.0)))
    hole = vp.plan.hole
    for k in np.flatnonzero(vp.frames.in_hole):
        t = np.minimum(vp.frames.t[k] + 0.002 * np.arange(1, vp.frames.q_path.shape[1] + 1), vp.plan.duration)
        (tip_plan, root_plan), (tip, root) = peg(vp.plan.evaluate(t)), peg(vp.frames.q_path[k])
        for a in (tip - hole.p_BH, root - root_plan + tip_plan - hole.p_BH):
            stray = max(stray, float(np.max(np.linalg.norm(np.cross(a, hole.axis_B), axis=1))))
    return stray


def test_the_plan_reports_what_it_keeps(planner, params):
    vp = planner.plan(HOLE_B, AXIS_B)
    ex = vp.execution
    assert ex.margin_m == params.servo.step_jolt_m > 0
    assert ex.peg_stray_m == pytest.approx(settled_stray_m(planner, vp), abs=1e-12)
    assert ex.peg_stray_m + ex.margin_m <= planner.clearance_m
    # independently, a checker of its own: the arm's bodies but the peg, frame by frame
    checker = CollisionChecker(params, planner.board)
    checker.set_hole(vp.plan.hole)
    phase = vp.plan.phase_index(vp.frames.t)
    inside = [k for k in range(len(vp.frames.t)) if vp.plan.phases[phase[k]].name in INSERTION]
    nearest = min(checker.board_distance(vp.frames.q_settled[k]) for k in inside)
    assert ex.clearance_m == pytest.approx(nearest, abs=1e-9)
    assert ex.clearance_m >= ex.margin_m


def test_a_margin_the_hole_cannot_give_is_infeasible_and_named(planner, params):
    stray = planner.plan(HOLE_B, AXIS_B).execution.peg_stray_m
    margin = planner.clearance_m - stray + 1e-4
    with pytest.raises(InfeasiblePlanError) as info:
        VerifiedPlanner(with_margin(params, margin)).plan(HOLE_B, AXIS_B)
    assert info.value.constraint == "peg_clearance"
    assert info.value.excess == pytest.approx(1e-4, abs=2e-5)


def test_a_line_is_checked_against_the_hole_the_servo_saw(planner, params):
    """After the visual servo the line's peg is checked against the hole's axis as the
    servo saw it: seen beside the line, the residual counts against the room, no more than
    the offset (the frames may choose the same counts, or ones nearer the seen axis); seen
    beyond what the room leaves, the line is infeasible and the peg's clearance named."""
    vp = planner.plan(HOLE_B, AXIS_B)
    q0 = vp.plan.evaluate(vp.plan.phases[0].t_end)  # the standoff, on the axis
    length, depth = vp.plan.standoff_m + vp.plan.depth_m, vp.plan.depth_m
    own = planner.plan_line_from(q0, length, depth, params.home_q)
    hole, side = own.plan.hole, np.array([0.0, 0.0, 1.0])
    base = own.execution.path_stray_m
    for offset in (2e-4, 4e-4):
        seen = HoleTarget(hole.p_BH + offset * side, hole.axis_B)
        line = planner.plan_line_from(q0, length, depth, params.home_q, hole=seen)
        assert line.plan.hole is seen
        stray = line.execution.path_stray_m
        assert stray <= base + offset + 1e-9
        assert stray == pytest.approx(settled_stray_m(planner, line), abs=1e-12)
    offset = planner.clearance_m - planner.margin_m + 1e-4
    with pytest.raises(InfeasiblePlanError) as info:
        planner.plan_line_from(
            q0, length, depth, params.home_q, hole=HoleTarget(hole.p_BH + offset * side, hole.axis_B)
        )
    assert info.value.constraint == "peg_clearance"
    assert "foreseen path" in str(info.value)


def test_the_depth_gives_way_to_the_margin_from_the_board(params, monkeypatch):
    """Where the frames leave an arm body within the margin of the board at the asked depth
    (here told so by the check, for the packaged arm's bracket meets the board's face only
    where the plan itself would touch it), the plan goes that much less deep, once."""
    planner = VerifiedPlanner(params)
    check = planner.verifier.verify_frames
    face = {"m": 0.022}  # deeper than this, the check finds a body within the margin

    def near_the_face(plan, frames, margin_m, check_collisions=True):
        ex = check(plan, frames, margin_m, check_collisions)
        excess = plan.depth_m - face["m"]
        if excess > 0:
            failure = Failure("body_clearance", "insert", 1.0, excess, "the arm comes near the board")
            ex = replace(ex, failures=[failure, *ex.failures])
        return ex

    monkeypatch.setattr(planner.verifier, "verify_frames", near_the_face)
    vp = planner.plan(HOLE_B, AXIS_B, depth_m=0.025)
    assert vp.plan.depth_m == pytest.approx(face["m"] - DEPTH_STEP_M, abs=1e-12)
    face["m"] = 0.012  # 0.6 of the asked 0.029 is deeper: refused, the constraint named
    assert face["m"] - DEPTH_STEP_M < MIN_DEPTH_SHARE * 0.029
    with pytest.raises(InfeasiblePlanError) as info:
        planner.plan(HOLE_B, AXIS_B, depth_m=0.029)
    assert info.value.constraint == "body_clearance"
