"""Planning time and plan duration on a fixed set of holes: the plan, its verification,
its servo frames and their check, and the whole verified plan a command waits for; against
two references measured in the same run: Drake's own Toppra on the same path and limits,
and toppra on a 2,000-point grid (the near-optimal duration). One core; each time is the
shortest of --repeats calls. Writes out/benchmarks/planning.json.

Usage: python -m benchmarks.planning [--holes 10] [--repeats 3]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np
from pydrake.multibody.optimization import Toppra
from pydrake.trajectories import PiecewisePolynomial

from benchmarks._common import best_of, pin_one_core, report
from pegbot.models import load_robot_params
from pegbot.planning.insertion import LINE_GRID, HoleTarget, InsertionRequest
from pegbot.planning.planner import VerifiedPlanner
from pegbot.planning.trajectories import spline_path, time_parameterize


def fixed_holes(n: int):
    rng = np.random.default_rng(7)
    for _ in range(n):
        r, z = rng.uniform(0.22, 0.28), rng.uniform(0.02, 0.13)
        yaw, pitch = rng.uniform(-2.0, -1.1), rng.uniform(-0.2, 0.2)
        yield (
            np.array([r * math.cos(yaw), r * math.sin(yaw), z]),
            np.array([math.cos(pitch) * math.cos(yaw), math.cos(pitch) * math.sin(yaw), math.sin(pitch)]),
        )


def drake_toppra(plant, s, q, limits, grid):
    path = PiecewisePolynomial.CubicWithContinuousSecondDerivatives(s, q.T, periodic_end_condition=False)
    t = Toppra(path, plant, grid)
    k = limits.scale
    t.AddJointVelocityLimit(-k * limits.velocity, k * limits.velocity)
    t.AddJointAccelerationLimit(-k * limits.acceleration, k * limits.acceleration)
    t.AddJointTorqueLimit(-k * limits.torque, k * limits.torque)
    result = t.SolvePathParameterization()
    return None if result is None else result.end_time()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--holes", type=int, default=10, help="number of fixed hole poses (count)")
    ap.add_argument("--repeats", type=int, default=3, help="timed calls per hole, the shortest kept (count)")
    ap.add_argument("--out", type=Path, help="JSON output path")
    args = ap.parse_args(argv)
    pin_one_core()
    params = load_robot_params()
    vp = VerifiedPlanner(params)
    planner = vp.planner
    plant = vp.dynamics.plant
    inv_dyn = planner.dyn.inverse_dynamics_along
    rows = []
    for p, a in fixed_holes(args.holes):
        req = InsertionRequest(HoleTarget.make(p, a), params.home_q)
        (options, _), ik_t = best_of(lambda req=req: planner.line_options(req), args.repeats)
        plan, plan_t = best_of(lambda req=req: planner.plan(req), args.repeats)
        rep, verify_t = best_of(lambda plan=plan: vp.verifier.verify(plan), args.repeats)
        rep_fast, verify_fast_t = best_of(
            lambda plan=plan: vp.verifier.verify(plan, check_collisions=False), args.repeats
        )
        # what `pegbot plan` and the mission wait for: the plan, its verification, its servo
        # frames (each chosen on the servos' foreseen path in the hole) and their check
        frames, frames_t = best_of(lambda plan=plan: vp.quantizer.frames(plan), args.repeats)
        _, frames_check_t = best_of(
            lambda plan=plan, frames=frames: vp.verifier.verify_frames(plan, frames, vp.margin_m),
            args.repeats,
        )
        _, whole_t = best_of(lambda p=p, a=a: vp.plan(p, a), args.repeats)
        # references on the insertion line of the chosen branch, same limits
        option = next(o for o in options if o.branch == plan.branch)
        s, q_line = option.s, option.q_line
        path = spline_path(s, q_line)
        grid = np.linspace(s[0], s[-1], LINE_GRID)
        ours, ours_t = best_of(
            lambda path=path, grid=grid: (
                time_parameterize(path, planner.limits, inv_dyn, gridpoints=grid).duration
            ),
            args.repeats,
        )
        drake, drake_t = best_of(
            lambda s=s, q_line=q_line, grid=grid: drake_toppra(plant, s, q_line, planner.limits, grid),
            args.repeats,
        )
        fine = time_parameterize(path, planner.limits, inv_dyn, gridpoints=2000).duration
        rows.append(
            {
                "hole_B": "[" + ", ".join(f"{v:.3f}" for v in p) + "]",
                "ik_path_ms": ik_t * 1e3,
                "plan_ms": plan_t * 1e3,
                "verify_ms": verify_t * 1e3,
                "verify_no_coll_ms": verify_fast_t * 1e3,
                "frames_ms": frames_t * 1e3,
                "frames_check_ms": frames_check_t * 1e3,
                "verified_plan_ms": whole_t * 1e3,
                "plan_s": plan.duration,
                "line_ours_ms": ours_t * 1e3,
                "line_drake_ms": drake_t * 1e3,
                "line_ours_s": ours,
                "line_drake_s": drake if drake is not None else float("nan"),
                "line_fine_s": fine,
                "passed": rep.passed and rep_fast.passed,
            }
        )
    med = lambda k: float(np.median([r[k] for r in rows]))  # noqa: E731
    extra = {
        "median_plan_plus_verify_ms": float(np.median([r["plan_ms"] + r["verify_ms"] for r in rows])),
        "median_plan_ms": med("plan_ms"),
        "median_verify_ms": med("verify_ms"),
        "median_frames_ms": med("frames_ms"),
        "median_frames_check_ms": med("frames_check_ms"),
        "median_verified_plan_ms": med("verified_plan_ms"),
        "median_line_toppra_vs_drake_time_ratio": float(
            np.median([r["line_ours_ms"] / r["line_drake_ms"] for r in rows])
        ),
        "max_duration_over_fine_grid": float(max(r["line_ours_s"] / r["line_fine_s"] - 1 for r in rows)),
        "median_duration_drake_over_ours": float(
            np.median([r["line_drake_s"] / r["line_ours_s"] for r in rows])
        ),
        "all_verified": all(r["passed"] for r in rows),
    }
    report("planning", rows, extra, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
