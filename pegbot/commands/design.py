"""`pegbot design`: size the arm before building it (lengths m, masses kg, voltages V)."""

from __future__ import annotations

import itertools
import os
import sys

import numpy as np

from pegbot.commands._common import (
    EXIT_OK,
    check_output_dir,
    check_servo_name,
    emit,
    finite_float,
    load_params,
    write_atomic,
)
from pegbot.commands.options import add_command, json_option
from pegbot.exceptions import UsageError

MAX_STEPS = 12


def _range(name: str, values) -> tuple[float, float]:
    lo, hi = values
    if not (0.0 < lo <= hi):
        raise UsageError(f"--{name} {lo:g} {hi:g}: give 0 < MIN <= MAX (m)")
    if hi > 1.0:
        raise UsageError(f"--{name} {lo:g} {hi:g}: over 1 m; metres?")
    return lo, hi


def _check(args, reference) -> list[tuple[float, float]]:
    """The options checked against the reference robot; the a2, a3, a4 ranges (m)."""
    from pegbot.models.arm_design import MIN_A4_M

    check_servo_name(args.servo, reference)
    if not 2 <= args.steps <= MAX_STEPS:
        raise UsageError(f"--steps {args.steps}: give 2 to {MAX_STEPS} values a range")
    if args.supply_voltage is not None:
        lo, hi = min(reference.servo.voltages_v), max(reference.servo.voltages_v)
        if not lo <= args.supply_voltage <= hi:
            raise UsageError(
                f"--supply-voltage {args.supply_voltage:g}: the {reference.servo.model}'s figures cover "
                f"{lo:g}-{hi:g} V"
            )
    if args.workers < 1:
        raise UsageError(f"--workers must be at least 1, got {args.workers}")
    ranges = [_range("a2", args.a2), _range("a3", args.a3)]
    ranges.append(_range("a4", args.a4) if args.a4 is not None else (reference.dh.a[3], reference.dh.a[3]))
    if ranges[2][0] < MIN_A4_M:
        raise UsageError(
            f"--a4 from {ranges[2][0]:g} m: the last link carries the peg, at least {MIN_A4_M:g} m"
        )
    return ranges


def _evaluate(tasks, workers: int, quiet: bool) -> list[dict]:
    """Each candidate's record, computed in `workers` spawned processes."""
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor

    from tqdm import tqdm

    from pegbot.design import evaluate_candidate
    from pegbot.evaluation.pool import end_workers, exit_with_parent

    candidates = []
    bar = tqdm(total=len(tasks), desc="candidates", unit="arm", disable=quiet or not sys.stderr.isatty())
    # spawned, not forked: the parent has Drake loaded, whose threads a fork does not copy
    # the workers leave a Ctrl-C or hangup to this process, which ends them at once
    with ProcessPoolExecutor(
        max_workers=workers,
        mp_context=multiprocessing.get_context("spawn"),
        initializer=exit_with_parent,
        initargs=(os.getpid(),),
    ) as pool:
        try:
            for record in pool.map(evaluate_candidate, tasks):
                candidates.append(record)
                bar.update(1)
        except BaseException:
            end_workers(pool)
            raise
        finally:
            bar.close()
    return candidates


def cmd_design(args) -> int:
    import json

    from pegbot.design import DesignTask, best_candidate, placements, plot_design
    from pegbot.mission import SearchConfig

    reference = load_params(args)
    ranges = _check(args, reference)
    out = check_output_dir(args.out, "design folder") if args.out else None
    grids = [np.linspace(lo, hi, args.steps) if hi > lo else np.array([lo]) for lo, hi in ranges]
    tilts, ref_file, d1 = tuple(SearchConfig().tilts_rad), str(reference.file), float(reference.dh.d[0])
    tasks = [
        DesignTask(tuple(round(float(x), 9) for x in a), d1, args.supply_voltage, ref_file, tilts)
        for a in itertools.product(*grids)
    ]
    candidates = _evaluate(tasks, args.workers, args.json)
    fraction = reference.servo.usable_torque_fraction
    best = best_candidate(candidates, fraction)
    data = {
        "candidates": candidates,
        "best": best,
        "placements": [list(p) for p in placements(reference.task)],
        "usable_torque_fraction": fraction,
        "supply_voltage_v": args.supply_voltage or reference.servo.supply_voltage_v,
        "servo": reference.servo.model,
    }
    written = []
    if out is not None:
        out.mkdir(parents=True, exist_ok=True)
        a4 = best["a_m"][2] if best else float(grids[2][len(grids[2]) // 2])
        plot, report = out / "design.png", out / "design.json"
        write_atomic(plot, lambda tmp: plot_design(candidates, a4, tmp, fraction, best))
        write_atomic(report, lambda tmp: tmp.write_text(json.dumps(data, indent=2)))
        written = [plot, report]
    emit(
        data,
        args.json,
        "\n".join(_table(data, len(placements(reference.task))) + [f"wrote {p}" for p in written]),
    )
    return EXIT_OK


def _table(data: dict, n_placements: int) -> list[str]:
    """The candidates as a table (m, kg, share of stall torque) and the best of them."""
    fraction, best = data["usable_torque_fraction"], data["best"]
    lines = [
        f"{len(data['candidates'])} candidates over {n_placements} board placements ({data['servo']}, "
        f"{data['supply_voltage_v']:g} V; usable torque {fraction:g} of stall)",
        "  a2 m    a3 m    a4 m    reach   mass kg torque",
    ]
    for c in data["candidates"]:
        t = "  n/a " if c["torque_share_max"] is None else f"{c['torque_share_max']:.3f}"
        if c["search_view_margin_px"] is None:
            t += "   (no search pose sees the task's range)"
        a = "  ".join(f"{x:.4f}" for x in c["a_m"])
        lines.append(f"  {a}  {c['reach_share']:.3f}   {c['mass_kg']:.3f}   {t}")
    if best is None:
        lines.append("best: none plans every placement within the usable torque; widen the ranges")
    else:
        lines.append(
            f"best: a = {', '.join(f'{a:.4f}' for a in best['a_m'])} m, {best['mass_kg']:.3f} kg, "
            f"torque {best['torque_share_max']:.3f} of stall; pegbot model new --out DIR --a "
            + " ".join(f"{a:.4f}" for a in best["a_m"])
        )
    return lines


def register(sub) -> None:
    p = add_command(
        sub,
        "design",
        cmd_design,
        "size the arm: plan the task's board placements on candidate link lengths (m)",
        json_option(),
    )
    kw = {"nargs": 2, "type": finite_float, "metavar": ("MIN", "MAX")}
    p.add_argument("--a2", required=True, help="shoulder-to-elbow lengths to try (m)", **kw)
    p.add_argument("--a3", required=True, help="elbow-to-wrist lengths to try (m)", **kw)
    p.add_argument("--a4", help="wrist-to-tip lengths to try (m; default: robot.toml's)", **kw)
    p.add_argument("--steps", type=int, default=5, metavar="N", help="values per range (count, 2-12)")
    p.add_argument("--servo", metavar="NAME", help="the servo model (default: robot.toml's, MG996R)")
    p.add_argument(
        "--supply-voltage",
        type=finite_float,
        metavar="V",
        help="the servos' supply (V; default: robot.toml's)",
    )
    p.add_argument(
        "--workers", type=int, default=os.cpu_count() or 1, help="processes (count; default: one per core)"
    )
    p.add_argument(
        "--out", metavar="DIR", help="write design.png (reach and torque over a2 x a3) and design.json"
    )
