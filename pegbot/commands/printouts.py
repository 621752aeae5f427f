"""The sheets `pegbot calibrate board|gauge|target` print: each at true size on an A4 page
(PDF), written atomically."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from pegbot.commands._common import (
    write_atomic,
)


def target_pdf(out: Path, board) -> None:
    """The three dark rings at true size on an A4 page (vector), the board's outline and a
    cross at the hole's centre, to glue on the board and drill through."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Annulus, Rectangle

    w_mm, h_mm = 210.0, 297.0
    fig = plt.figure(figsize=(w_mm / 25.4, h_mm / 25.4))
    ax = fig.add_axes([0, 0, 1, 1])
    ax.set_xlim(-w_mm / 2, w_mm / 2)
    ax.set_ylim(-h_mm / 2, h_mm / 2)
    ax.set_aspect("equal")
    ax.set_axis_off()
    half = 500 * board.ring_width_m
    for r in board.ring_centre_radii_m:
        ax.add_patch(Annulus((0, 0), 1000 * r + half, 2 * half, color="black", lw=0))
    bw, bh = 1000 * board.width_m, 1000 * board.height_m
    ax.add_patch(Rectangle((-bw / 2, -bh / 2), bw, bh, fill=False, lw=0.3, ls="--"))
    cross = 1000 * board.hole_radius_m
    ax.plot([-cross, cross], [0, 0], "k-", lw=0.3)
    ax.plot([0, 0], [-cross, cross], "k-", lw=0.3)
    ax.text(
        0,
        -bh / 2 - 8,
        f"pegbot target: print at 100 %, cut on the dashed line ({bw:g} x {bh:g} mm), drill a "
        f"{2 * cross:g} mm hole at the cross",
        ha="center",
        fontsize=7,
    )
    save(fig, out)


def image_pdf(out: Path, image: np.ndarray, width_m: float, height_m: float, caption: str) -> None:
    """`image` on an A4 page at its true size (m), with a caption under it."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(210 / 25.4, 297 / 25.4))
    left, bottom = (0.21 - width_m) / 2 / 0.21, (0.297 - height_m) / 2 / 0.297
    ax = fig.add_axes([left, bottom, width_m / 0.21, height_m / 0.297])
    ax.imshow(image, cmap="gray", vmin=0, vmax=255, interpolation="nearest")
    ax.set_axis_off()
    fig.text(0.5, bottom - 0.02, caption, ha="center", va="top", fontsize=7)
    fig.text(0.5, 0.04, "A4 page (210 x 297 mm); print without scaling", ha="center", fontsize=6)
    save(fig, out)


def gauge_pdf(out: Path, radius_m: float) -> None:
    """A half-circle protractor (ticks every degree, long every 5, numbered every 15) of
    `radius_m`, centre marked: hold the horn's axis on the centre, read its arm's angle."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(210 / 25.4, 297 / 25.4))
    s = 1000 * radius_m
    size = 1.25 * s
    w_mm, h_mm = 210.0, 297.0
    ax = fig.add_axes(
        [(w_mm / 2 - size) / w_mm, (h_mm / 2 - size / 2) / h_mm, 2 * size / w_mm, 1.25 * size / h_mm]
    )
    ax.set_xlim(-size, size)
    ax.set_ylim(-0.25 * size, size)
    ax.set_aspect("equal")
    ax.set_axis_off()
    for deg in range(0, 181):
        a = np.radians(deg)
        r0 = s * (0.85 if deg % 5 == 0 else 0.92)
        ax.plot(
            [r0 * np.cos(a), s * np.cos(a)], [r0 * np.sin(a), s * np.sin(a)], "k-", lw=0.3 if deg % 5 else 0.6
        )
        if deg % 15 == 0:
            ax.text(
                0.78 * s * np.cos(a), 0.78 * s * np.sin(a), f"{deg}", ha="center", va="center", fontsize=6
            )
        if deg % 45 == 0:
            ax.plot([0, s * np.cos(a)], [0, s * np.sin(a)], "k-", lw=0.25)
    ax.plot([-s, s], [0, 0], "k-", lw=0.5)
    ax.plot(0, 0, "k+", ms=12)
    ax.text(0, -0.12 * s, f"pegbot angle gauge, radius {s:g} mm: print at 100 %", ha="center", fontsize=7)
    save(fig, out)


def save(fig, out: Path) -> None:
    import matplotlib.pyplot as plt

    try:
        write_atomic(out, lambda tmp: fig.savefig(tmp))
    finally:
        plt.close(fig)
