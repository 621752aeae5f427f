"""An evaluation's plots: error histograms (mm) and success against the calibration errors."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def write_plots(summary: dict, out_dir: Path) -> list[Path]:
    """Error histograms and success against the calibration error's size."""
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
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    ok = np.array([e["success"] for e in eps])
    for ax, key, scale, label in (
        (axes[0], "joint_offset_max_abs_rad", 180 / np.pi, "largest joint offset (deg)"),
        (axes[1], "camera_offset_max_abs_m", 1000, "largest camera offset (mm)"),
    ):
        x = np.array([e[key] for e in eps]) * scale
        ax.scatter(x[ok], np.ones(ok.sum()), marker="|", color="tab:green", s=200, label="success")
        ax.scatter(x[~ok], np.zeros((~ok).sum()), marker="|", color="tab:red", s=200, label="failure")
        ax.set_yticks([0, 1], ["failed", "succeeded"])
        ax.set_xlabel(label)
    axes[0].legend(loc="center right")
    fig.suptitle(f"{summary['approach']}: {summary['successes']}/{summary['episodes']} succeeded")
    fig.tight_layout()
    p2 = out_dir / "success_vs_calibration.png"
    fig.savefig(p2, dpi=100)
    plt.close(fig)
    return [p1, p2]
