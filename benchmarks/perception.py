"""Milliseconds per 640x480 frame and centre error (px) of the project's detector against
cv2.HoughCircles (HOUGH_GRADIENT and HOUGH_GRADIENT_ALT, each with the same concentric
grouping and ring verification) on one generated set, in the same run, and of the
project's detector with a peg drawn in front of the board, its pixels ignored (as in a
mission frame). One core; each view's time is the shortest of --repeats detections.
Writes out/benchmarks/perception.json.

Usage: python -m benchmarks.perception [--positives 40] [--negatives 20] [--repeats 3]
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
from pathlib import Path

import cv2
import numpy as np

from benchmarks._common import best_of, pin_one_core, report
from pegbot.models import load_robot_params
from pegbot.models.board import load_board
from pegbot.perception.geometry import estimate_hole
from pegbot.perception.hough import OpenCVHough, SeedHough
from pegbot.perception.peg import peg_ignore_mask
from pegbot.perception.synthetic import ViewOptions, look_at_board, render_view
from pegbot.perception.target import TargetDetector, _group


def generated_set(intr, board, n_pos: int, n_neg: int):
    rng = np.random.default_rng(11)
    views = []
    for i in range(n_pos):
        dist = rng.uniform(0.12, 0.30)
        X = look_at_board(
            dist,
            np.radians(rng.uniform(-15, 15)),
            rng.uniform(-np.pi, np.pi),
            rng.uniform(-0.2, 0.2, 2) * dist * np.array([0.5, 0.35]),
        )
        opts = ViewOptions(
            lighting_gradient=rng.uniform(0, 0.8),
            lighting_angle_rad=rng.uniform(0, 6.3),
            blur_sigma_px=rng.uniform(0, 1.5),
            noise_grey=rng.uniform(0, 6),
            depth_noise_m=0.001,
            distractors=[{"x": 0.055, "y": rng.uniform(-0.06, 0.06), "r": 0.01, "width": 0.003}]
            if i % 2
            else [],
            supersample=2,
            seed=i,
        )
        views.append((True, render_view(intr, board, X, opts)))
    negatives = [(0.011, 0.017), (0.017,), (), (0.023,)]
    for i in range(n_neg):
        b = dataclasses.replace(board, ring_centre_radii_m=negatives[i % len(negatives)])
        d = (
            []
            if i % 2
            else [
                {"x": 0.04, "y": 0.0, "r": 0.012, "width": 0.003},
                {"x": -0.035, "y": 0.03, "r": 0.02, "width": 0.003},
            ]
        )
        X = look_at_board(rng.uniform(0.12, 0.3), np.radians(rng.uniform(-15, 15)))
        views.append(
            (False, render_view(intr, b, X, ViewOptions(distractors=d, noise_grey=3, supersample=2, seed=i)))
        )
    return views


PEG_BGR = (40, 150, 200)  # brass, as perception.peg expects


def with_peg(view):
    """The view with a peg drawn in front of the board, as the arm's own peg stands in a
    mission frame: from just below the hole to the image's bottom edge, pointing at the
    hole (its width falls with the board's distance), and the mask the mission ignores."""
    u, v = view.uv_true
    half_w = int(round(20 * 0.125 / view.p_C_true[2]))
    color = view.color.copy()
    h = color.shape[0]
    cv2.rectangle(color, (int(u - half_w), int(v + 5)), (int(u + half_w), h), PEG_BGR, -1)
    cv2.ellipse(color, (int(u), int(v + 5)), (half_w, max(2, half_w // 2)), 0, 0, 360, PEG_BGR, -1)
    return color, peg_ignore_mask(color)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--positives", type=int, default=40, help="views with the target (count)")
    ap.add_argument("--negatives", type=int, default=20, help="views without it (count)")
    ap.add_argument(
        "--repeats", type=int, default=3, help="timed detections per view, the shortest kept (count)"
    )
    ap.add_argument("--out", type=Path, help="JSON output path")
    args = ap.parse_args(argv)
    pin_one_core()
    cv2.setNumThreads(1)
    params = load_robot_params()
    intr = params.camera.intrinsics
    views = generated_set(intr, load_board(), args.positives, args.negatives)
    rows, extra = [], {}
    for name, backend in [
        ("pegbot (seed Hough)", SeedHough()),
        ("cv2 HOUGH_GRADIENT", OpenCVHough(cv2.HOUGH_GRADIENT)),
        ("cv2 HOUGH_GRADIENT_ALT", OpenCVHough(cv2.HOUGH_GRADIENT_ALT)),
    ]:
        det = TargetDetector(backend)
        det.detect(views[0][1].color)
        times, errs, raw_errs, hole_errs, found_pos, found_neg = [], [], [], [], 0, 0
        for positive, v in views:
            d, best = best_of(lambda v=v, det=det: det.detect(v.color), args.repeats)
            times.append(best)
            if positive and d.found:
                found_pos += 1
                errs.append(float(np.linalg.norm(d.target.uv - v.uv_true)))
                groups = _group(d.circles, det.params.group_distance_px)
                raw_errs.append(min(float(np.linalg.norm(c - v.uv_true)) for c, _ in groups))
                h = estimate_hole(d.target, np.rint(v.depth_m * 1000) / 1000, intr)
                if h is not None:
                    hole_errs.append(float(np.linalg.norm(h.p_C - v.p_C_true)))
            elif not positive and d.found:
                found_neg += 1
        rows.append(
            {
                "detector": name,
                "ms_median": float(np.median(times) * 1e3),
                "ms_p90": float(np.percentile(times, 90) * 1e3),
                "found_pos": f"{found_pos}/{args.positives}",
                "found_neg": f"{found_neg}/{args.negatives}",
                "err_px_median": float(np.median(errs)) if errs else float("nan"),
                "err_px_worst": float(np.max(errs)) if errs else float("nan"),
                "raw_hough_err_px_median": float(np.median(raw_errs)) if raw_errs else float("nan"),
                "hole_mm_worst": float(np.max(hole_errs) * 1e3) if hole_errs else float("nan"),
            }
        )
    extra["frames_per_30fps_frame_time"] = 1000 / 30 / rows[0]["ms_median"]
    # the project's detector on the positives with the peg in view, its pixels ignored
    det = TargetDetector(SeedHough())
    times, errs = [], []
    for positive, v in views:
        if not positive:
            continue
        color, ignore = with_peg(v)
        d, best = best_of(lambda c=color, m=ignore: det.detect(c, m), args.repeats)
        times.append(best)
        if d.found:
            errs.append(float(np.linalg.norm(d.target.uv - v.uv_true)))
    extra["peg_in_view_ms_median"] = float(np.median(times) * 1e3)
    extra["peg_in_view_found"] = f"{len(errs)}/{len(times)}"
    extra["peg_in_view_err_px_median"] = float(np.median(errs)) if errs else float("nan")
    extra["peg_in_view_err_px_worst"] = float(np.max(errs)) if errs else float("nan")
    report("perception", rows, extra, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
