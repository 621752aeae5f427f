"""`pegbot plan`: a time-optimal, verified insertion plan (m, rad, s)."""

from __future__ import annotations

import json

import numpy as np

from pegbot.commands._common import (
    EXIT_OK,
    EXIT_UNREACHABLE,
    bounded_float,
    check_angles_rad,
    check_output_file,
    check_point_m,
    emit,
    finite_float,
    load_params,
    write_atomic,
)
from pegbot.commands.options import add_command, json_option
from pegbot.planning.defaults import DEPTH_M, STANDOFF_M

# no insertion line of an arm this size is longer than this (m): more is a unit mistake
MAX_LINE_M = 1.0


def cmd_plan(args) -> int:
    from pegbot.planning.exceptions import InfeasiblePlanError
    from pegbot.planning.plan_io import plot_plan
    from pegbot.planning.planner import VerifiedPlanner

    params = load_params(args)
    check_point_m("--hole", args.hole)
    outputs = {
        "out": (args.out, "plan", (".json",)),
        "plot": (args.plot, "plot", (".png", ".pdf", ".svg")),
        "html": (args.html, "preview", (".html",)),
    }
    for path, what, suffixes in outputs.values():
        if path is not None:
            check_output_file(path, what, suffixes)
    planner = VerifiedPlanner(params)
    q_from = np.array(args.q_from) if args.q_from is not None else None
    if q_from is not None:
        check_angles_rad("--from", q_from)
    try:
        vp = planner.plan(args.hole, args.axis, q_from, standoff_m=args.standoff, depth_m=args.depth)
    except InfeasiblePlanError as e:
        emit(e.to_json(), args.json, f"infeasible: {e}")
        return EXIT_UNREACHABLE
    data = planner.to_json(vp)
    if args.out is not None:
        write_atomic(args.out, lambda tmp: tmp.write_text(json.dumps(data)))
    if args.plot is not None:
        write_atomic(args.plot, lambda tmp: plot_plan(data, tmp, params.joint_names))
    if args.html:
        from pegbot.preview import write_plan_preview

        write_atomic(args.html, lambda tmp: write_plan_preview(params, vp.plan, tmp))
    if args.json:
        print(json.dumps(data))
    else:
        r = data["peak_ratio"]
        print(
            f"feasible plan: {data['duration_s']:.3f} s ({vp.plan.branch}, pitch {vp.plan.phi:.4f} rad)\n"
            + "".join(
                f"  {p['name']:9s} {p['t_start']:7.3f} -> {p['t_end']:7.3f} s\n" for p in data["phases"]
            )
            + f"  peak/limit: velocity {r['velocity']:.3f}, acceleration {r['acceleration']:.3f}, "
            f"torque {r['torque']:.3f}\n"
            f"  insertion deviation {data['insertion_deviation_m'] * 1000:.2e} mm; "
            f"{planner.quantizer.codec.unit}s' quantisation {data['quantisation_error_m'] * 1000:.3f} mm; "
            f"hole clearance {data['hole_clearance_m'] * 1000:.1f} mm\n"
            f"  settled peg within {data['peg_stray_m'] * 1000:.2f} mm of the axis; arm to board "
            f"{data['clearance_m'] * 1000:.2f} mm; margin kept {data['margin_m'] * 1000:.2f} mm"
            + "".join(f"\n  wrote {p}" for p in (args.out, args.plot, args.html) if p)
        )
    return EXIT_OK


def register(sub) -> None:
    p = add_command(
        sub, "plan", cmd_plan, "plan, verify and sample a time-optimal insertion (m, rad, s)", json_option()
    )
    p.add_argument(
        "--hole",
        nargs=3,
        type=finite_float,
        required=True,
        metavar=("X", "Y", "Z"),
        help="centre of the hole's mouth in the base frame B (m)",
    )
    p.add_argument(
        "--axis",
        nargs=3,
        type=finite_float,
        metavar=("AX", "AY", "AZ"),
        help="hole axis, into the hole (unitless; default: horizontal radial, pitch free within 0.2 rad)",
    )
    p.add_argument(
        "--from",
        dest="q_from",
        nargs=4,
        type=finite_float,
        metavar=("Q1", "Q2", "Q3", "Q4"),
        help="start (and end) configuration (rad; default: the home pose of robot.toml)",
    )
    p.add_argument(
        "--standoff",
        type=bounded_float(0.0, MAX_LINE_M, "m", hint="metres?"),
        default=STANDOFF_M,
        help="pre-insert distance from the mouth (m)",
    )
    p.add_argument(
        "--depth",
        type=bounded_float(0.0, MAX_LINE_M, "m", open_low=True, hint="metres?"),
        default=DEPTH_M,
        help="insertion depth (m)",
    )
    p.add_argument("--out", metavar="PLAN.json", help="write the plan JSON for `pegbot execute`")
    p.add_argument("--plot", metavar="PLOT.png", help="plot q (rad), qd (rad/s), tau (N m) against limits")
    p.add_argument(
        "--html", metavar="PREVIEW.html", help="write a Meshcat preview of the plan (self-contained HTML)"
    )
