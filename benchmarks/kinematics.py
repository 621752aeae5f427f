"""FK and IK throughput: the analytic solvers against Drake's FK and numerical IK.

Runs on one core. Prints a table and writes out/benchmarks/kinematics.json.
Usage: python -m benchmarks.kinematics [--n 100000] [--drake-ik 100]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import Solve

from benchmarks._common import best_time, pin_one_core, report
from pegbot.models import load_robot_params
from pegbot.models.plant import build_arm_plant
from pegbot.planning.kinematics import ArmKinematics


def drake_ik(arm, kin, p, d, q0):
    ik = InverseKinematics(arm.plant)
    ik.AddPositionConstraint(arm.frame_E, np.zeros(3), arm.frame_B, p - 1e-10, p + 1e-10)
    ik.AddAngleBetweenVectorsConstraint(arm.frame_B, d, arm.frame_E, np.array([1.0, 0, 0]), 0.0, 1e-9)
    result = Solve(ik.prog(), q0)
    return result.is_success(), result.GetSolution(ik.q())


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=100_000, help="targets in the batched runs (count)")
    ap.add_argument(
        "--drake-ik", type=int, default=100, help="targets solved by Drake's numerical IK (count)"
    )
    ap.add_argument("--out", type=Path, help="JSON output path")
    args = ap.parse_args(argv)
    pin_one_core()
    params = load_robot_params()
    kin = ArmKinematics.from_params(params)
    arm = build_arm_plant(params)
    plant = arm.plant
    ctx = plant.CreateDefaultContext()
    rng = np.random.default_rng(0)
    lo, hi = params.limits.lower, params.limits.upper
    Q = rng.uniform(lo, hi, (args.n, 4))
    P, phi = kin.tool_point(Q), kin.pitch(Q)
    rows = []

    # forward kinematics
    t_fk1 = best_time(lambda: kin.fk(Q[0]), number=2000)
    t_tp1 = best_time(lambda: kin.tool_point(Q[0]), number=2000)

    def drake_fk(q):
        plant.SetPositions(ctx, q)
        return plant.CalcRelativeTransform(ctx, arm.frame_B, arm.frame_E)

    t_dfk1 = best_time(lambda: drake_fk(Q[0]), number=2000)
    t_fkN = best_time(lambda: kin.fk(Q), repeat=3)
    t_tpN = best_time(lambda: kin.tool_point(Q), repeat=3)
    rows += [
        {"what": "FK single, DH 4x4", "per_call_us": t_fk1 * 1e6, "per_s": 1 / t_fk1},
        {"what": "FK single, closed-form point", "per_call_us": t_tp1 * 1e6, "per_s": 1 / t_tp1},
        {"what": "FK single, Drake (reference)", "per_call_us": t_dfk1 * 1e6, "per_s": 1 / t_dfk1},
        {"what": f"FK batch {args.n}, DH 4x4", "per_call_us": t_fkN / args.n * 1e6, "per_s": args.n / t_fkN},
        {"what": f"FK batch {args.n}, point", "per_call_us": t_tpN / args.n * 1e6, "per_s": args.n / t_tpN},
    ]

    # inverse kinematics
    t_ik1 = best_time(lambda: kin.ik(P[0], phi[0]), number=2000)
    p0, phi0, near0 = P[0], float(phi[0]), 0.5 * (lo + hi)
    t_ikn = best_time(lambda: kin.ik_nearest(p0, phi0, near0), number=20000)
    p0l, near0l = p0.tolist(), near0.tolist()
    t_iknl = best_time(lambda: kin.ik_nearest(p0l, phi0, near0l), number=20000)
    t_all1 = best_time(lambda: kin.ik_all(P[0], phi[0]), number=2000)
    t_ikN = best_time(lambda: kin.ik_batch(P, phi), repeat=3)
    q_b, real, within, _ = kin.ik_batch(P, phi)
    n_solutions = int(real.sum())
    m = args.drake_ik
    n_ok = 0
    err_drake = err_ours = agree = 0.0
    t0 = time.perf_counter()
    for i in range(m):
        ok, q = drake_ik(arm, kin, P[i], kin.tool_direction(Q[i]), 0.5 * (lo + hi))
        n_ok += ok
        if ok:
            err_drake = max(err_drake, float(np.abs(kin.tool_point(q) - P[i]).max()))
            sols = kin.ik_all(P[i], kin.pitch(q))
            near = min(sols, key=lambda s: np.linalg.norm(np.angle(np.exp(1j * (s.q - q)))))
            agree = max(agree, float(np.abs(kin.tool_point(near.q) - kin.tool_point(q)).max()))
    t_dik = (time.perf_counter() - t0) / m
    # ik_nearest over the same targets Drake was timed on (a mean, as Drake's), where reachable
    targets = [(P[i], float(phi[i])) for i in range(m)]

    def ik_nearest_all():
        for p_i, phi_i in targets:
            kin.ik_nearest(p_i, phi_i, near0)

    t_ikn_set = best_time(ik_nearest_all, repeat=5) / m
    for i in range(m):
        for s in kin.ik_all(P[i], phi[i]):
            err_ours = max(err_ours, float(np.abs(kin.tool_point(s.q) - P[i]).max()))
    rows += [
        {"what": "IK single, chosen solution", "per_call_us": t_ik1 * 1e6, "per_s": 1 / t_ik1},
        {"what": "IK single, ik_nearest (arrays in)", "per_call_us": t_ikn * 1e6, "per_s": 1 / t_ikn},
        {"what": "IK single, ik_nearest (floats in)", "per_call_us": t_iknl * 1e6, "per_s": 1 / t_iknl},
        {"what": "IK single, all branches", "per_call_us": t_all1 * 1e6, "per_s": 1 / t_all1},
        {"what": "IK single, Drake numerical (reference)", "per_call_us": t_dik * 1e6, "per_s": 1 / t_dik},
        {
            "what": f"IK single, ik_nearest on Drake's {m} targets",
            "per_call_us": t_ikn_set * 1e6,
            "per_s": 1 / t_ikn_set,
        },
        {"what": f"IK batch {args.n} targets", "per_call_us": t_ikN / args.n * 1e6, "per_s": args.n / t_ikN},
        {
            "what": f"IK batch, real solutions ({n_solutions})",
            "per_call_us": t_ikN / n_solutions * 1e6,
            "per_s": n_solutions / t_ikN,
        },
    ]
    extra = {
        "ik_single_speedup_vs_drake": t_dik / t_ik1,
        "ik_nearest_speedup_vs_drake": t_dik / t_ikn,
        "ik_nearest_floats_speedup_vs_drake": t_dik / t_iknl,
        "ik_nearest_same_targets_speedup_vs_drake": t_dik / t_ikn_set,
        "fk_single_speedup_vs_drake": t_dfk1 / t_tp1,
        "batched_ik_solutions_per_s": n_solutions / t_ikN,
        "batched_ik_targets_per_s": args.n / t_ikN,
        "drake_ik_successes": f"{n_ok}/{m}",
        "drake_ik_max_position_error_m": err_drake,
        "analytic_ik_max_position_error_m": err_ours,
        "analytic_vs_drake_same_branch_max_diff_m": agree,
    }
    report("kinematics", rows, extra, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
