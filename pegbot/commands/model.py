"""`pegbot model` and `pegbot model new`: the model files in force, and an arm of your own."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pegbot.commands._common import (
    EXIT_OK,
    calibration_id,
    check_output_dir,
    check_output_file,
    check_servo_name,
    emit,
    finite_float,
    load_params,
    write_atomic,
)
from pegbot.commands.options import add_command, json_option


def _link_masses(params) -> dict[str, float]:
    """Each of the arm's bodies' mass (kg) as Drake loads the URDF (its held joints fixed)."""
    from pegbot.models.plant import build_arm_plant

    arm = build_arm_plant(params)
    plant = arm.plant
    return {plant.get_body(i).name(): plant.get_body(i).default_mass() for i in plant.GetBodyIndices(arm.arm)}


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
        "joints": list(params.joint_names),
        "held_joints_rad": dict(params.held_joints),
        "link_masses_kg": _link_masses(params),
    }
    data["parts"] = dict(params.parts.items())
    lines = _model_lines(params, cal, meta, own_file, sim_file)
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


def _model_lines(params, cal, meta: dict, own_file, sim_file) -> list[str]:
    """What `pegbot model` says of the files in force, the DH table and the calibrations."""
    lines = [
        f"robot: {params.name} ({params.file})",
        "parts: " + ", ".join(f"{role} {kind}" for role, kind in params.parts.items()),
        f"arm URDF: {params.arm_urdf}",
        f"car URDF: {params.car_urdf}",
        f"DH (alpha rad, a m, d m), from {params.dh_source}: "
        + ", ".join(
            f"({al:.6g}, {a:.6g}, {d:.6g})"
            for al, a, d in zip(params.dh.alpha, params.dh.a, params.dh.d, strict=True)
        ),
        "joints (rad): "
        + ", ".join(
            f"{n} [{lo:.4f}, {hi:.4f}]"
            for n, lo, hi in zip(params.joint_names, params.limits.lower, params.limits.upper, strict=True)
        )
        + "".join(f"; {n} held at {q:g}" for n, q in params.held_joints.items()),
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
    return lines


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
    design = _design(ArmDesign, args)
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


# an arm design's fields and the option that gives each
DESIGN_FLAGS = {"a2": "--a A2", "a3": "--a A3", "a4": "--a A4", "d1": "--d1"}


def _design(cls, args):
    """The ArmDesign of --a, --d1 and --link-mass; a bad length named by its flag."""
    import re

    from pegbot.exceptions import UsageError
    from pegbot.models.exceptions import ParameterError

    try:
        return cls(tuple(args.a), args.d1, None if args.link_mass is None else tuple(args.link_mass))
    except ParameterError as e:
        mass = re.fullmatch(r"link_mass\[(\d)\]", e.key)
        flag = f"--link-mass M{mass.group(1)}" if mass else DESIGN_FLAGS.get(e.key, e.key)
        raise UsageError(f"{flag}: {e.reason}") from None


def register(sub) -> None:
    p = add_command(
        sub,
        "model",
        cmd_model,
        "the model files in force (robot.toml, URDFs, calibration); --urdf writes the arm's",
        json_option(),
    )
    p.add_argument(
        "--urdf",
        metavar="PATH.urdf",
        help="also write the arm's URDF with the calibration laid over it there: the limits in force "
        "(rad) and camera_color_optical_frame at the calibrated mount (m, kg)",
    )
    actions = p.add_subparsers(dest="model_action", metavar="new")
    n = add_command(
        actions,
        "new",
        cmd_model_new,
        "write robot.toml and arm.urdf for an arm of the packaged kind with your link lengths (m)",
        json_option(),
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
