"""`pegbot detect`: the three-ring target in an image (px; m with depth)."""

from __future__ import annotations

from pegbot.commands._common import (
    EXIT_OK,
    check_output_file,
    emit,
    load_params,
    write_atomic,
)
from pegbot.commands.options import add_command, json_option
from pegbot.exceptions import UsageError


def cmd_detect(args) -> int:
    import cv2

    from pegbot.perception.annotate import annotate
    from pegbot.perception.exceptions import ImageReadError
    from pegbot.perception.geometry import estimate_hole
    from pegbot.perception.hough import make_backend
    from pegbot.perception.sources import read_color, read_depth
    from pegbot.perception.target import TargetDetector

    params = load_params(args)
    if args.annotate:
        check_output_file(args.annotate, "annotated image", (".png", ".jpg", ".jpeg"))
    intr = params.camera.intrinsics
    try:
        color = read_color(args.image)
        depth = read_depth(args.depth, color.shape[:2], params.camera.depth_unit_m) if args.depth else None
    except ImageReadError as e:
        raise UsageError(str(e)) from None
    if depth is not None and color.shape[:2] != (intr.height, intr.width):
        raise UsageError(
            f"{args.image}: {color.shape[1]}x{color.shape[0]} px, but the camera's intrinsics are for "
            f"{intr.width}x{intr.height}; back-projection needs images of that size"
        )
    detection = TargetDetector(make_backend(args.backend)).detect(color)
    target = None
    if detection.target is not None:
        target = detection.target.to_json()
        if depth is not None:
            hole = estimate_hole(detection.target, depth, intr)
            if hole is not None:
                target["p_C"] = hole.p_C.tolist()
                target["n_C"] = hole.n_C.tolist()
    data = {
        "found": detection.found,
        "target": target,
        "circles": [{"uv": [c.u, c.v], "r": c.r} for c in detection.circles],
        "elapsed_s": detection.elapsed_s,
    }
    if args.annotate:
        drawn = annotate(color, detection)

        def write(tmp):
            if not cv2.imwrite(str(tmp), drawn):
                raise OSError(f"OpenCV could not write {tmp}")

        write_atomic(args.annotate, write)
    if target is None:
        text = f"no target ({len(detection.circles)} circles, {detection.elapsed_s * 1000:.1f} ms)"
    else:
        text = (
            f"target at ({target['uv'][0]:.2f}, {target['uv'][1]:.2f}) px, rings "
            f"{', '.join(f'{r:.1f}' for r in target['radii_px'])} px, confidence {target['confidence']:.2f}"
        )
        if "p_C" in target:
            text += f"\n  hole p_C = [{', '.join(f'{v:.4f}' for v in target['p_C'])}] m, axis n_C = " + (
                f"[{', '.join(f'{v:.3f}' for v in target['n_C'])}]"
            )
    emit(data, args.json, text)
    return EXIT_OK


def register(sub) -> None:
    p = add_command(
        sub, "detect", cmd_detect, "find the three-ring target in an image (px; m with depth)", json_option()
    )
    p.add_argument("image", help="colour or grey PNG/JPEG")
    p.add_argument(
        "--depth", metavar="DEPTH.png", help="16-bit depth PNG in mm (0 = invalid), aligned to the image"
    )
    p.add_argument(
        "--backend",
        choices=["hough", "opencv"],
        default="hough",
        help="circle finder: the seed's Hough transform or cv2.HoughCircles",
    )
    p.add_argument("--annotate", metavar="OUT.png", help="write the image with what was found drawn on it")
