"""Plan, verify and quantise in one call: what the command line and the mission use."""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from pegbot.models import RobotParams
from pegbot.models.board import BoardSpec, load_board
from pegbot.planning.defaults import DEPTH_M, STANDOFF_M
from pegbot.planning.dynamics import ArmDynamics
from pegbot.planning.exceptions import InfeasiblePlanError
from pegbot.planning.insertion import (
    AXIS_MISS_TOL_M,
    HoleTarget,
    InsertionPlanner,
    InsertionRequest,
    Plan,
)
from pegbot.planning.plan_io import plan_to_json
from pegbot.planning.servo_frames import ServoFrames, ServoQuantizer, ServoState
from pegbot.planning.verification import ExecutionCheck, PlanVerifier, VerificationReport


@dataclass
class VerifiedPlan:
    """A plan that passed verification, with its report and its servo frames."""

    plan: Plan
    report: VerificationReport
    frames: ServoFrames
    execution: ExecutionCheck | None = None


MIN_DEPTH_SHARE = 0.6  # a plan may go this share of the asked depth, to keep the margin
DEPTH_STEP_M = 5e-4  # and that much less deep again than the margin's shortfall


class VerifiedPlanner:
    """Plans an insertion, verifies it independently and samples it for the servos."""

    def __init__(self, params: RobotParams, board: BoardSpec | None = None):
        self.params = params
        self.board = board or load_board()
        self.dynamics = ArmDynamics(params)
        self.planner = InsertionPlanner(params, self.dynamics)
        self.verifier = PlanVerifier(params, self.board, self.dynamics)
        self.quantizer = ServoQuantizer(params, self.dynamics)

    @property
    def clearance_m(self) -> float:
        """The peg's room in the hole (m): the hole's radius less the peg's."""
        return self.board.clearance_m(self.params.tool.peg_radius_m)

    @property
    def margin_m(self) -> float:
        """What every plan keeps beyond where its frames settle (m): the servos' step jolt."""
        return self.params.servo.step_jolt_m

    def plan(
        self,
        p_BH,
        axis_B=None,
        q_start=None,
        *,
        standoff_m: float = STANDOFF_M,
        depth_m: float = DEPTH_M,
        check_collisions: bool = True,
        axis_miss_tol_m: float = AXIS_MISS_TOL_M,
    ) -> VerifiedPlan:
        """Plan to the hole at p_BH (m, frame B) along axis_B (free pitch when None).

        Where an arm body would come nearer the board than the margin (`margin_m`) at
        `depth_m`, the plan goes that much less deep, down to MIN_DEPTH_SHARE of it. Raises
        InfeasiblePlanError when no plan exists or the verification fails.
        """
        q_start = self.params.home_q if q_start is None else np.asarray(q_start, dtype=float)
        request = InsertionRequest(
            HoleTarget.make(p_BH, axis_B),
            q_start,
            standoff_m=standoff_m,
            depth_m=depth_m,
            axis_given=axis_B is not None,
            axis_miss_tol_m=axis_miss_tol_m,
        )
        try:
            return self._verified(self.planner.plan(request), check_collisions)
        except InfeasiblePlanError as e:
            # an arm body too near the board at full depth: insert less deep, once
            shallower = depth_m - e.excess - DEPTH_STEP_M if e.constraint == "body_clearance" else 0.0
            if shallower < MIN_DEPTH_SHARE * depth_m:
                raise
        return self._verified(self.planner.plan(replace(request, depth_m=shallower)), check_collisions)

    def plan_line_from(
        self,
        q0,
        length_m: float,
        inside_m: float,
        q_return,
        direction_B: np.ndarray | None = None,
        servos: ServoState | None = None,
        hole: HoleTarget | None = None,
    ) -> VerifiedPlan:
        """A straight insertion from q0 along `direction_B` (default: the tool's current axis)
        after a visual servo, verified for limits and torques (the board's pose is the
        servo's, not modelled here), its frames sent from `servos` (where the servos
        stand), the peg's foreseen path in the hole kept within the clearance, less the
        margin, of the axis of `hole` as the servo saw it (default: the line's own), so the
        servo's residual counts against the room. Lengths in m."""
        plan = self.planner.plan_line_from(
            q0, length_m, inside_m, np.asarray(q_return, dtype=float), direction_B=direction_B, hole=hole
        )
        return self._verified(plan, check_collisions=False, servos=servos)

    def _verified(self, plan: Plan, check_collisions: bool, servos: ServoState | None = None) -> VerifiedPlan:
        """Verify `plan` (raising InfeasiblePlanError with the first failure) and sample it."""
        report = self.verifier.verify(plan, check_collisions=check_collisions)
        _raise_first(report.failures)
        frames = self.quantizer.frames(plan, start=servos)
        self._check_servo_range(plan, frames)
        execution = self.verifier.verify_frames(plan, frames, self.margin_m, check_collisions)
        _raise_first(execution.failures)
        return VerifiedPlan(plan, report, frames, execution)

    def _check_servo_range(self, plan: Plan, frames: ServoFrames) -> None:
        """Raise InfeasiblePlanError (constraint "servo_range") where a frame needs a count
        that its servo's pulse range cannot give: the board would clamp it."""
        codec = self.quantizer.codec
        excess = codec.range_excess(frames.needed_counts)
        if not (excess > 0).any():
            return
        i, j = np.unravel_index(np.argmax(excess), excess.shape)
        cal = codec.calibrations[j]
        raw = float(frames.needed_counts[i, j])
        t = float(frames.t[i])
        phase = plan.phases[plan.phase_index(np.array([t]))[0]].name
        lo, hi = cal.reach_rad()
        raise InfeasiblePlanError(
            f"the plan needs the {cal.joint} at {frames.q_planned[i, j]:.4f} rad at t = {t:.2f} s ({phase}): "
            f"{codec.unit} {raw:.1f}, outside its servo's {codec.range_words(j)}, which reach {lo:.4f} to "
            f"{hi:.4f} rad; the board would clamp it. Re-seat the horn by a spline tooth or re-calibrate "
            "the servo (docs/calibration.md), or move the target",
            constraint="servo_range",
            phase=phase,
            t=t,
            excess=float(excess[i, j]),
            joint=cal.joint,
        )

    def to_json(self, vp: VerifiedPlan) -> dict:
        return plan_to_json(
            vp.plan,
            vp.report,
            vp.frames,
            self.quantizer.codec,
            self.dynamics,
            self.clearance_m,
            execution=vp.execution,
        )


def _raise_first(failures) -> None:
    """Raise InfeasiblePlanError with the first of a verification's `failures`, if any."""
    if failures:
        f = failures[0]
        raise InfeasiblePlanError(
            f"the plan fails verification: {f.message}",
            constraint=f.constraint,
            phase=f.phase,
            t=f.t,
            excess=f.excess,
        )
