"""`pegbot ik`: inverse kinematics, a tool point (m) to every branch (rad)."""

from __future__ import annotations

import math

import numpy as np

from pegbot.commands._common import (
    EXIT_OK,
    EXIT_UNREACHABLE,
    angles,
    arm_kinematics,
    check_point_m,
    emit,
    finite_float,
)
from pegbot.commands.options import add_command, json_option
from pegbot.exceptions import UsageError
from pegbot.planning.exceptions import OutsideJointLimitsError, UnreachableError


def _solution_json(s) -> dict:
    return {"q": s.q.tolist(), "within_limits": s.within_limits, "branch": s.branch}


def cmd_ik(args) -> int:
    p = np.array([args.x, args.y, args.z], dtype=float)
    check_point_m("the tool point", p)
    near = angles(args.near, args.degrees) if args.near is not None else None
    if args.solver == "drake":
        return _drake_ik(args, p, near)
    if args.axis is not None:
        raise UsageError("--axis is for --solver drake (the closed form takes --phi)")
    k = arm_kinematics(args)
    try:
        if args.phi is None:
            res = k.ik_free_pitch(p)
            if near is not None:
                res = k.ik(p, res.phi, near)
        else:
            phi = math.radians(args.phi) if args.degrees else args.phi
            res = k.ik(p, phi, near)
    except UnreachableError as e:
        emit({"error": "unreachable", "message": str(e), "miss_m": e.miss_m}, args.json, f"error: {e}")
        return EXIT_UNREACHABLE
    except OutsideJointLimitsError as e:
        data = {
            "error": "outside_limits",
            "message": str(e),
            "excess_rad": e.excess_rad,
            "solutions": [_solution_json(s) for s in e.solutions],
        }
        emit(data, args.json, f"error: {e}")
        return EXIT_UNREACHABLE
    out = np.degrees(res.q) if args.degrees else res.q
    unit = "deg" if args.degrees else "rad"
    data = {
        "q": res.q.tolist(),
        "phi": res.phi,
        "branch": res.branch,
        "solutions": [_solution_json(s) for s in res.solutions],
    }
    phi = math.degrees(res.phi) if args.degrees else res.phi
    lines = [f"q = [{', '.join(f'{v:.6f}' for v in out)}] {unit} ({res.branch}, phi = {phi:.6f} {unit})"]
    for s in res.solutions:
        qs = np.degrees(s.q) if args.degrees else s.q
        mark = "within limits" if s.within_limits else "outside limits"
        lines.append(f"  {s.branch:17s} [{', '.join(f'{v:.6f}' for v in qs)}] {unit}  {mark}")
    emit(data, args.json, "\n".join(lines))
    return EXIT_OK


def _drake_ik(args, p: np.ndarray, near) -> int:
    """`pegbot ik --solver drake`: Drake's numerical IK on the robot's URDF."""
    from pegbot.commands._common import load_params
    from pegbot.planning.exceptions import NumericalIKError
    from pegbot.planning.numerical_ik import NumericalIK

    if args.axis is not None:
        d = np.array(args.axis, dtype=float)
        if np.linalg.norm(d) < 1e-9:
            raise UsageError("--axis must not be zero")
    elif args.phi is not None:
        phi = math.radians(args.phi) if args.degrees else args.phi
        yaw = math.atan2(p[1], p[0])
        d = np.array([math.cos(phi) * math.cos(yaw), math.cos(phi) * math.sin(yaw), math.sin(phi)])
    else:
        raise UsageError("--solver drake needs the tool's direction: --axis DX DY DZ or --phi")
    try:
        q = NumericalIK(load_params(args)).solve(p, d, near)
    except NumericalIKError as e:
        emit({"error": "unreachable", "message": str(e), "miss_m": e.best_miss_m}, args.json, f"error: {e}")
        return EXIT_UNREACHABLE
    out = np.degrees(q) if args.degrees else q
    unit = "deg" if args.degrees else "rad"
    data = {"q": q.tolist(), "solver": "drake", "axis": (d / np.linalg.norm(d)).tolist()}
    emit(data, args.json, f"q = [{', '.join(f'{v:.6f}' for v in out)}] {unit} (Drake's numerical IK)")
    return EXIT_OK


def register(sub) -> None:
    p = add_command(
        sub, "ik", cmd_ik, "inverse kinematics: tool point (m) -> every branch (rad)", json_option()
    )
    for axis in "xyz":
        p.add_argument(
            axis, type=finite_float, metavar=axis.upper(), help=f"tool point's {axis} in the base frame B (m)"
        )
    p.add_argument(
        "--phi",
        type=finite_float,
        help="tool pitch q2+q3+q4 (rad; deg with --degrees); "
        "default: the pitch with the best joint-limit margin",
    )
    p.add_argument(
        "--near",
        nargs=4,
        type=finite_float,
        metavar=("Q1", "Q2", "Q3", "Q4"),
        help="choose the solution nearest these angles (rad)",
    )
    p.add_argument(
        "--solver",
        choices=("closed", "drake"),
        default="closed",
        help="closed: the closed form, every branch; drake: Drake's numerical IK on the URDF "
        "(any serial arm; needs --phi or --axis)",
    )
    p.add_argument(
        "--axis",
        nargs=3,
        type=finite_float,
        metavar=("DX", "DY", "DZ"),
        help="with --solver drake: the tool's axis in B (any length; unitless)",
    )
    p.add_argument(
        "--degrees",
        action="store_true",
        help="the angles given (--phi, --near) and printed in degrees (JSON stays in rad)",
    )
