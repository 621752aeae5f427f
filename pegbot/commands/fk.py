"""`pegbot fk`: forward kinematics, joint angles (rad) to the tool pose (m, rad)."""

from __future__ import annotations

import math

from pegbot.commands._common import (
    EXIT_OK,
    angles,
    arm_kinematics,
    check_angles_rad,
    emit,
    finite_float,
)
from pegbot.commands.options import add_command, json_option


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


def register(sub) -> None:
    p = add_command(
        sub, "fk", cmd_fk, "forward kinematics: joint angles -> tool pose (m, rad)", json_option()
    )
    for i in range(1, 5):  # four positionals: argparse cannot name the items of one
        p.add_argument(
            f"q{i}", type=finite_float, metavar=f"Q{i}", help=f"joint angle q{i} (rad; deg with --degrees)"
        )
    p.add_argument(
        "--degrees", action="store_true", help="the angles given and printed in degrees (JSON stays in rad)"
    )
