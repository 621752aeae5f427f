"""Plans keep the servos' step-jolt margin where their frames settle: the peg from the hole's
wall, the arm's other bodies from the board."""

from dataclasses import replace

import numpy as np
import pytest

from pegbot.planning.exceptions import InfeasiblePlanError
from pegbot.planning.planner import VerifiedPlanner
from pegbot.planning.verification import INSERTION, CollisionChecker

HOLE_B = [0.0, -0.25, 0.05]
AXIS_B = [0.0, -1.0, 0.0]


def with_margin(params, margin_m):
    return replace(params, servo=replace(params.servo, step_jolt_m=margin_m))


@pytest.fixture(scope="module")
def planner(params):
    return VerifiedPlanner(params)


def settled_stray_m(planner, vp) -> float:
    """Independently: the largest distance across the insert and retract lines of the
    settled peg (tip and root) from the planned one (m)."""
    kin, L = planner.quantizer.kin, planner.params.tool.peg_length_m

    def peg(q):
        tip = kin.tool_point(q)
        return tip, tip - L * kin.tool_direction(q)

    phase = vp.plan.phase_index(vp.frames.t)
    stray = 0.0
    for i, ph in enumerate(vp.plan.phases):
        if ph.line is None:
            continue
        m = phase == i
        d = ph.line[1]
        for a, b in zip(peg(vp.frames.q_settled[m]), peg(vp.frames.q_planned[m]), strict=True):
            stray = max(stray, float(np.max(np.linalg.norm(np.cross(a - b, d), axis=1), initial=0.0)))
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


def test_the_depth_gives_way_to_the_margin_from_the_board(planner):
    deep = 0.029  # the arm's bracket within the margin of the board's face there
    vp = planner.plan(HOLE_B, AXIS_B, depth_m=deep)
    assert vp.plan.depth_m < deep
    assert vp.execution.clearance_m >= planner.margin_m
    shallow = planner.plan(HOLE_B, AXIS_B, depth_m=vp.plan.depth_m)
    assert shallow.plan.depth_m == vp.plan.depth_m  # that depth keeps the margin as asked
