"""`pegbot fk`, `ik` and `model`: the arm's kinematics and its URDF (m, rad)."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from pegbot.commands._common import (
    EXIT_OK,
    EXIT_UNREACHABLE,
    angles,
    arm_kinematics,
    calibration_id,
    check_angles_rad,
    check_output_dir,
    check_output_file,
    check_point_m,
    check_servo_name,
    emit,
    finite_float,
    load_params,
    write_atomic,
)
from pegbot.planning.exceptions import OutsideJointLimitsError, UnreachableError


def cmd_fk(args) -> int:
    k = arm_kinematics(args)
    q = angles([args.q1, args.q2, args.q3, args.q4], args.degrees)
    check_angles_rad("q", q)
    X = k.fk(q)
    data = {"p_BE": X[:3, 3].tolist(), "phi": float(k.pitch(q)), "X_BE": X.tolist()}
    p = X[:3, 3]
    phi = f"{math.degrees(data['phi']):.6f} deg" if args.degrees else f"{data['phi']:.6f} rad"
    text = f"p_BE = [{p[0]:.6f}, {p[1]:.6f}, {p[2]:.6f}] m, phi = {phi}\n" + "\n".join(
        "  " + " ".join(f"{v: .6f}" for v in row) for row in X
    )
    emit(data, args.json, text)
    return EXIT_OK


def _solution_json(s) -> dict:
    return {"q": s.q.tolist(), "within_limits": s.within_limits, "branch": s.branch}


def cmd_ik(args) -> int:
    k = arm_kinematics(args)
    p = np.array([args.x, args.y, args.z], dtype=float)
    check_point_m("the tool point", p)
    near = angles(args.near, args.degrees) if args.near is not None else None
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


def cmd_model(args) -> int:
    from pegbot.models.calibration import META_TABLE, robot_calibration_file
    from pegbot.models.toml_table import read_toml

    params = load_params(args)
    sim_file = robot_calibration_file(params.name, calibration_id(args), simulated=True)
    own_file = robot_calibration_file(params.name, calibration_id(args))
    if args.urdf:
        check_output_file(args.urdf, "URDF", (".urdf",))
    cal = params.calibration_file
    meta = read_toml(cal).get(META_TABLE, {}) if cal is not None else {}
    data = {
        "robot": str(params.file),
        "robot_name": params.name,
        "calibration_robot": meta.get("robot", params.name) if cal is not None else None,
        "sim_calibration": str(sim_file) if sim_file.is_file() else None,
        "arm_urdf": str(params.arm_urdf),
        "car_urdf": str(params.car_urdf),
        "calibration": str(cal) if cal is not None else None,
        "calibration_summary": meta,
        "dh": {"alpha": list(params.dh.alpha), "a": list(params.dh.a), "d": list(params.dh.d)},
        "dh_source": params.dh_source,
        "limits_rad": {"lower": params.limits.lower.tolist(), "upper": params.limits.upper.tolist()},
        "servo_narrowed": list(params.servo_narrowed),
    }
    lines = [
        f"robot: {params.name} ({params.file})",
        f"arm URDF: {params.arm_urdf}",
        f"car URDF: {params.car_urdf}",
        f"DH (alpha rad, a m, d m), from {params.dh_source}: "
        + ", ".join(
            f"({al:.6g}, {a:.6g}, {d:.6g})"
            for al, a, d in zip(params.dh.alpha, params.dh.a, params.dh.d, strict=True)
        ),
    ]
    if cal is None:
        lines.append(
            f"calibration: none ({own_file} when pegbot calibrate has written it, or --calibration FILE)"
        )
    else:
        what = ", ".join(f"{k} {v}" for k, v in meta.items() if isinstance(v, (int, float, str)))
        lines.append(
            f"calibration: {cal}, made for {meta.get('robot', params.name)}" + (f" ({what})" if what else "")
        )
    if sim_file.is_file():
        lines.append(
            f"calibration made in simulation: {sim_file} "
            "(pegbot sim, demo and eval read it; no real robot's command)"
        )
    for name in params.servo_narrowed:
        j = params.joint_names.index(name)
        u = params.urdf_limits
        lines.append(
            f"  {name}: its servo reaches {params.limits.lower[j]:.4f} to {params.limits.upper[j]:.4f} rad "
            f"of the URDF's {u.lower[j]:.4f} to {u.upper[j]:.4f} rad (plans stay inside)"
        )
    if args.urdf:
        from pegbot.models.urdf_arm import CAMERA_OPTICAL_FRAME, calibrated_urdf

        out = Path(args.urdf)
        text = calibrated_urdf(params)
        write_atomic(out, lambda tmp: tmp.write_text(text))
        lines.append(
            f"wrote {out}: {params.arm_urdf} with the limits in force and {CAMERA_OPTICAL_FRAME} at the "
            "calibrated camera mount"
        )
        data["urdf_written"] = str(out)
    emit(data, args.json, "\n".join(lines))
    return EXIT_OK


def cmd_model_new(args) -> int:
    """Write DIR/robot.toml, DIR/arm.urdf (and the packaged car) for an arm of the packaged
    kind with the given lengths, its search pose matched to the packaged camera view."""
    from pegbot.design import write_new_arm
    from pegbot.exceptions import UsageError
    from pegbot.mission import SearchConfig
    from pegbot.models.arm_design import ArmDesign

    reference = load_params(args)
    check_servo_name(args.servo, reference)
    out = check_output_dir(args.out, "arm folder")
    taken = [n for n in ("robot.toml", "arm.urdf", "car.urdf") if (out / n).exists()]
    if taken:
        raise UsageError(f"{out} holds {', '.join(taken)} already: pick another --out or remove them")
    design = ArmDesign(tuple(args.a), args.d1, None if args.link_mass is None else tuple(args.link_mass))
    params, view_px = write_new_arm(design, out, reference, SearchConfig().tilts_rad)
    home = params.home_q
    data = {
        "robot": str(out / "robot.toml"),
        "arm_urdf": str(out / "arm.urdf"),
        "dh": {"alpha": list(params.dh.alpha), "a": list(params.dh.a), "d": list(params.dh.d)},
        "pitch_links_kg": design.mass_kg(),
        "home_q_rad": home.tolist(),
        "search_view_margin_px": view_px,
    }
    text = (
        f"wrote {out / 'robot.toml'}, {out / 'arm.urdf'} and {out / 'car.urdf'}\n"
        f"  links a2, a3, a4 = {', '.join(f'{a:.4g}' for a in design.a_m)} m, d1 = {design.d1_m:.4g} m; "
        f"pitch links {design.mass_kg():.3f} kg\n"
        f"  search pose {np.round(home, 4).tolist()} rad, the task's holes in view ({view_px:.0f} px spare)\n"
        f"next: pegbot model --params {out / 'robot.toml'}, then pegbot plan / sim / calibrate arm with it"
    )
    emit(data, args.json, text)
    return EXIT_OK


def register(sub, common) -> None:
    p = sub.add_parser("fk", parents=[common], help="forward kinematics: joint angles -> tool pose (m, rad)")
    for i in range(1, 5):  # four positionals: argparse cannot name the items of one
        p.add_argument(
            f"q{i}", type=finite_float, metavar=f"Q{i}", help=f"joint angle q{i} (rad; deg with --degrees)"
        )
    p.add_argument(
        "--degrees", action="store_true", help="the angles given and printed in degrees (JSON stays in rad)"
    )
    p.add_argument("--json", action="store_true", help="print JSON {p_BE (m), phi (rad), X_BE (4x4, m)}")
    p.set_defaults(func=cmd_fk)

    p = sub.add_parser(
        "ik", parents=[common], help="inverse kinematics: tool point (m) -> every branch (rad)"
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
        "--degrees",
        action="store_true",
        help="the angles given (--phi, --near) and printed in degrees (JSON stays in rad)",
    )
    p.add_argument(
        "--json", action="store_true", help="print JSON {q (rad), solutions: [{q, within_limits, branch}]}"
    )
    p.set_defaults(func=cmd_ik)

    p = sub.add_parser(
        "model",
        parents=[common],
        help="the model files in force (robot.toml, URDFs, calibration); --urdf writes the arm's",
    )
    p.add_argument(
        "--urdf",
        metavar="PATH.urdf",
        help="also write the arm's URDF with the calibration laid over it there: the limits in force "
        "(rad) and camera_color_optical_frame at the calibrated mount (m, kg)",
    )
    p.add_argument(
        "--json", action="store_true", help="print JSON {robot, arm_urdf, car_urdf, calibration, ...}"
    )
    p.set_defaults(func=cmd_model)
    actions = p.add_subparsers(dest="model_action", metavar="new")
    n = actions.add_parser(
        "new",
        parents=[common],
        help="write robot.toml and arm.urdf for an arm of the packaged kind with your link lengths (m)",
    )
    n.add_argument(
        "--out", required=True, metavar="DIR", help="folder to write robot.toml, arm.urdf, car.urdf"
    )
    n.add_argument(
        "--a",
        nargs=3,
        type=finite_float,
        required=True,
        metavar=("A2", "A3", "A4"),
        help="link lengths (m): shoulder to elbow, elbow to wrist, wrist to the peg's tip",
    )
    n.add_argument(
        "--d1", type=finite_float, default=0.023, metavar="M", help="yaw horn to shoulder axis (m)"
    )
    n.add_argument(
        "--link-mass",
        nargs=3,
        type=finite_float,
        metavar=("M2", "M3", "M4"),
        help="each pitch link's mass with what it carries (kg); default: the packaged brackets' "
        "mass per metre, the servos, the peg and the camera",
    )
    n.add_argument("--servo", metavar="NAME", help="the servo model (default: robot.toml's, MG996R)")
    n.add_argument(
        "--json", action="store_true", help="print JSON {robot, arm_urdf, dh, pitch_links_kg, home_q_rad}"
    )
    n.set_defaults(func=cmd_model_new)
