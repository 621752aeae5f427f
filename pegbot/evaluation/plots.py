"""An evaluation's plots: error histograms (mm) and success against the calibration errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_plots(summary: dict, out_dir: Path) -> list[Path]:
    """Error histograms (errors.png) and, where the sweep drew joint or camera offsets,
    success against their size (success_vs_calibration.png); the paths written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out_dir.mkdir(parents=True, exist_ok=True)
    eps = summary["episodes_detail"]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, key, title in zip(
        axes, ("hole_estimate", "insertion"), ("hole estimate error", "insertion lateral error"), strict=True
    ):
        data = np.array(summary["errors_m"][key]) * 1000
        ax.hist(data, bins=20, color="tab:blue")
        ax.set_xlabel(f"{title} (mm)")
        ax.set_ylabel("episodes")
    fig.tight_layout()
    p1 = out_dir / "errors.png"
    fig.savefig(p1, dpi=100)
    plt.close(fig)
    drawn = [
        (key, scale, label)
        for key, scale, label, most in (
            (
                "joint_offset_max_abs_rad",
                180 / np.pi,
                "largest joint offset (deg)",
                summary["joint_offset_max_rad"],
            ),
            ("camera_offset_max_abs_m", 1000, "largest camera offset (mm)", summary["camera_offset_max_m"]),
        )
        if most > 0
    ]
    if not drawn:  # the sweep drew no calibration error: nothing to plot success against
        return [p1]
    fig, axes = plt.subplots(1, len(drawn), figsize=(5 * len(drawn), 3.6), squeeze=False)
    ok = np.array([e["success"] for e in eps])
    for ax, (key, scale, label) in zip(axes[0], drawn, strict=True):
        x = np.array([e[key] for e in eps]) * scale
        for sel, y, colour, name in ((ok, 1, "tab:green", "succeeded"), (~ok, 0, "tab:red", "failed")):
            if sel.any():
                ax.scatter(x[sel], np.full(sel.sum(), y), marker="|", color=colour, s=200, label=name)
        ax.set_yticks([0, 1], ["failed", "succeeded"])
        ax.set_ylim(-0.5, 1.5)
        ax.set_xlabel(label)
    axes[0][0].legend(loc="center right")
    fig.suptitle(f"{summary['approach']}: {summary['successes']}/{summary['episodes']} succeeded")
    fig.tight_layout()
    p2 = out_dir / "success_vs_calibration.png"
    fig.savefig(p2, dpi=100)
    plt.close(fig)
    return [p1, p2]
