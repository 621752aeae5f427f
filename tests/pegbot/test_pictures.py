"""The pictures a user reads: design.png writes each cell's value, rings the best arm, draws
the usable torque, and no two of its labels run into each other (matplotlib's own layout);
an evaluation without calibration errors draws no plot against them."""

from itertools import combinations

import numpy as np
from matplotlib.text import Text

from pegbot.design import design_figure
from pegbot.evaluation.plots import write_plots

OVERLAP_PX = 1.0  # two labels' boxes may touch by this much (px at the figure's dpi)


def candidates():
    rows = []
    for a2 in (0.08, 0.09, 0.1, 0.11):
        for a3 in (0.15, 0.16, 0.17):
            share = min(1.0, a2 / 0.1)
            rows.append(
                {
                    "a_m": [a2, a3, 0.095],
                    "reach_share": share,
                    "torque_share_max": 0.4 + 2.0 * (a2 - 0.08) + (a3 - 0.15),
                    "mass_kg": 0.25 + a2 + a3,
                }
            )
    return rows


def labels(fig):
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    texts = [t for t in fig.findobj(Text) if t.get_visible() and t.get_text().strip()]
    return [(t.get_text(), t.get_window_extent(renderer)) for t in texts]


def test_design_png_shows_its_values_the_best_arm_and_the_usable_torque():
    rows = candidates()
    best = min(
        (c for c in rows if c["reach_share"] >= 1.0 and c["torque_share_max"] <= 0.8),
        key=lambda c: c["mass_kg"],
    )
    fig = design_figure(rows, 0.095, 0.8, best)
    found = labels(fig)
    text = [t for t, _ in found]
    for c in rows:  # every cell's value, in both panels
        assert f"{c['reach_share']:.2f}" in text and f"{c['torque_share_max']:.2f}" in text
    assert any("best (ringed): a2 100 mm, a3 150 mm" in t for t in text)
    assert any("usable share (0.8)" in t for t in text)
    rings = [line for ax in fig.axes for line in ax.lines if line.get_marker() == "o"]
    assert len(rings) == 2 and all(np.allclose(r.get_xydata(), [[100.0, 150.0]]) for r in rings)
    overlapping = [
        (a, b)
        for (a, ba), (b, bb) in combinations(found, 2)
        if min(ba.x1, bb.x1) - max(ba.x0, bb.x0) > OVERLAP_PX
        and min(ba.y1, bb.y1) - max(ba.y0, bb.y0) > OVERLAP_PX
    ]
    assert overlapping == []


def test_a_sweep_without_calibration_errors_plots_none_against_them(tmp_path):
    episodes = [
        {"success": ok, "joint_offset_max_abs_rad": 0.0, "camera_offset_max_abs_m": 0.0}
        for ok in (True, False)
    ]
    summary = {
        "episodes_detail": episodes,
        "errors_m": {"hole_estimate": [0.01, 0.02], "insertion": [0.0001]},
        "joint_offset_max_rad": 0.0,
        "camera_offset_max_m": 0.0,
        "approach": "visual",
        "successes": 1,
        "episodes": 2,
    }
    written = write_plots(summary, tmp_path)
    assert [p.name for p in written] == ["errors.png"] and not (
        tmp_path / "success_vs_calibration.png"
    ).exists()
    summary["joint_offset_max_rad"] = 0.03
    assert [p.name for p in write_plots(summary, tmp_path)] == ["errors.png", "success_vs_calibration.png"]
