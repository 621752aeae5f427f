"""An image in, the hole in 3-D out: detect the three-ring target, fit the board's plane
from depth, and carry the hole into the arm's base frame B through the forward kinematics
and the camera mount (X_BC = X_BE(q) X_EC).

Without IMAGE it renders a synthetic view (board 0.18 m ahead, tilted 10 deg) and also
prints the error against the truth. Units: px, m, rad.

    python examples/detect_target.py [IMAGE --depth DEPTH.png] [--q Q1 Q2 Q3 Q4] [--annotate OUT.png]
"""

from __future__ import annotations

import argparse
import sys

import cv2
import numpy as np

from pegbot.models import load_robot_params
from pegbot.models.board import load_board
from pegbot.perception.annotate import annotate
from pegbot.perception.exceptions import PerceptionError
from pegbot.perception.geometry import estimate_hole, to_base
from pegbot.perception.sources import read_color, read_depth
from pegbot.perception.synthetic import ViewOptions, look_at_board, render_view
from pegbot.perception.target import TargetDetector
from pegbot.planning.kinematics import ArmKinematics


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("image", nargs="?", help="colour PNG/JPEG (default: a synthetic view)")
    ap.add_argument("--depth", help="16-bit depth PNG in mm aligned to the image")
    ap.add_argument(
        "--q", nargs=4, type=float, help="arm configuration when the image was taken (rad; default: home)"
    )
    ap.add_argument("--annotate", help="write the image with the detection drawn (PNG)")
    args = ap.parse_args(argv)
    params = load_robot_params()
    intr = params.camera.intrinsics
    truth = None
    try:
        if args.image:
            color = read_color(args.image)
            depth = read_depth(args.depth, color.shape[:2]) if args.depth else None
        else:
            view = render_view(
                intr,
                load_board(),
                look_at_board(0.18, np.radians(10), 0.3, (0.01, 0.005)),
                ViewOptions(lighting_gradient=0.5, blur_sigma_px=0.8, noise_grey=3),
            )
            color, depth, truth = view.color, np.rint(view.depth_m * 1000) / 1000, view
    except PerceptionError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    det = TargetDetector().detect(color)
    if args.annotate:
        cv2.imwrite(args.annotate, annotate(color, det))
    if not det.found:
        print(f"no target ({len(det.circles)} circles, {det.elapsed_s * 1e3:.1f} ms)")
        return 1
    t = det.target
    print(
        f"target at ({t.uv[0]:.3f}, {t.uv[1]:.3f}) px, confidence {t.confidence:.2f}, "
        f"{det.elapsed_s * 1e3:.1f} ms"
    )
    if truth is not None:
        print(f"  centre error {np.linalg.norm(t.uv - truth.uv_true):.3f} px")
    if depth is None:
        return 0
    hole = estimate_hole(t, depth, intr)
    if hole is None:
        print("  no valid depth around the target")
        return 1
    print(f"  hole p_C = {np.round(hole.p_C, 5).tolist()} m, axis n_C = {np.round(hole.n_C, 4).tolist()}")
    if truth is not None:
        print(f"  position error {np.linalg.norm(hole.p_C - truth.p_C_true) * 1e3:.3f} mm")
    q = np.array(args.q) if args.q else params.home_q
    p_B, n_B = to_base(hole.p_C, hole.n_C, ArmKinematics.from_params(params).fk(q), params.camera.X_EC)
    print(
        f"  in the base frame at q = {np.round(q, 4).tolist()} rad: p_B = {np.round(p_B, 5).tolist()} m, "
        f"axis {np.round(n_B, 4).tolist()}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
