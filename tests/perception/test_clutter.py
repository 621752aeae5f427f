"""The detector among clutter: never a distractor taken for the target (discs, single and
double rings, washers, text), the target found among them to within a pixel, on views
drawn at random (distance, tilt, roll, print scale, lighting, blur, noise)."""

import numpy as np
import pytest

from pegbot.models import load_robot_params
from pegbot.models.board import load_board
from pegbot.perception.synthetic import ViewOptions, clutter_options, look_at_board, render_view
from pegbot.perception.target import TargetDetector, TargetParams

N_VIEWS = 100
CENTRE_TOL_PX = 1.0


def _views(seed: int, target: bool):
    params, board = load_robot_params(), load_board()
    rng = np.random.default_rng(seed)
    for k in range(N_VIEWS):
        X = look_at_board(
            float(rng.uniform(0.12, 0.3)),
            float(rng.uniform(-0.3, 0.3)),
            float(rng.uniform(-0.3, 0.3)),
            rng.uniform(-0.02, 0.02, 2),
        )
        o = ViewOptions(
            distractors=clutter_options(rng, board, target, int(rng.integers(2, 8))),
            target=target,
            print_scale=float(rng.uniform(0.94, 1.03)),
            noise_grey=float(rng.uniform(0, 4)),
            blur_sigma_px=float(rng.uniform(0, 1.0)),
            lighting_gradient=float(rng.uniform(0, 0.5)),
            lighting_angle_rad=float(rng.uniform(0, 2 * np.pi)),
            background=float(rng.uniform(0.2, 0.7)),
            seed=k,
        )
        yield render_view(params.camera.intrinsics, board, X, o)


@pytest.mark.slow
def test_no_distractor_is_taken_for_the_target():
    det = TargetDetector()
    false = [k for k, v in enumerate(_views(451, target=False)) if det.detect(v.color).found]
    assert false == []


@pytest.mark.slow
def test_the_target_is_found_among_distractors():
    det = TargetDetector()
    errors = []
    for v in _views(452, target=True):
        d = det.detect(v.color)
        errors.append(np.hypot(*(d.target.uv - v.uv_true)) if d.found else np.inf)
    assert max(errors) <= CENTRE_TOL_PX


def test_three_rings_in_other_proportions_are_not_the_target():
    board = load_board()
    intr = load_robot_params().camera.intrinsics
    # three concentric rings at 8, 17 and 23 mm: the target's outer two and a ring too small
    fake = [{"kind": "ring", "x": 0.0, "y": 0.0, "r": 0.008, "width": 0.003}]
    o = ViewOptions(distractors=fake, target=False)
    for rc in board.ring_centre_radii_m[1:]:
        o.distractors.append({"kind": "ring", "x": 0.0, "y": 0.0, "r": rc, "width": board.ring_width_m})
    v = render_view(intr, board, look_at_board(0.2), o)
    assert not TargetDetector().detect(v.color).found
    # with the proportions' check off, the same view is taken for a target: the check is what rejects it
    assert TargetDetector(params=TargetParams(ring_ratios=None)).detect(v.color).found


def test_ratios_follow_the_board():
    board = load_board()
    p = TargetParams.for_board(board)
    r = board.ring_centre_radii_m
    assert p.ring_ratios == pytest.approx((r[0] / r[2], r[1] / r[2]))
    assert p.ratios_match([0.97 * x for x in r])  # any print scale
    assert not p.ratios_match([r[0] * 0.8, r[1], r[2]])


@pytest.mark.parametrize("target", [False, True])
def test_pegbot_detect_says_whether_the_target_is_among_the_clutter(tmp_path, target):
    """The command on a written clutter image: `found` false with none, the centre within a
    pixel with one."""
    import json
    import subprocess
    import sys

    import cv2

    view = next(_views(453, target))
    cv2.imwrite(str(tmp_path / "clutter.png"), view.color)
    r = subprocess.run(
        [sys.executable, "-m", "pegbot", "detect", str(tmp_path / "clutter.png"), "--json"],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stderr
    data = json.loads(r.stdout)
    assert data["found"] is target
    if target:
        assert np.hypot(*(np.array(data["target"]["uv"]) - view.uv_true)) <= CENTRE_TOL_PX
