"""A two-tone print (a ChArUco board, a page of text, a desk's grain) as geometry: its dark
pixels as rectangles in an OBJ, cached in the user's cache directory. Geometry, not a
texture: every render engine draws it alike (Drake's RenderEngineGl draws no OBJ texture
here) and its edges stay sharp at any distance. Vertices in m, the print in the z = 0
plane, x along the image's columns, y down its rows, facing -z."""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

import numpy as np

from pegbot.models.user_dirs import cache_dir


def black_rectangles(image: np.ndarray) -> list[tuple[int, int, int, int]]:
    """The black pixels of a two-tone image as rectangles (column, row, width, height) px:
    runs along each row, a run carried down while the rows below repeat it."""
    black = image < 128
    done: list[tuple[int, int, int, int]] = []
    open_runs: dict[tuple[int, int], int] = {}  # (first column, end column) -> first row
    for row in range(black.shape[0] + 1):
        runs = set()
        if row < black.shape[0]:
            edges = np.flatnonzero(np.diff(np.concatenate([[0], black[row].view(np.int8), [0]])))
            runs = set(zip(edges[::2].tolist(), edges[1::2].tolist(), strict=True))
        for run in list(open_runs):
            if run not in runs:
                top = open_runs.pop(run)
                done.append((run[0], top, run[1] - run[0], row - top))
        for run in runs:
            open_runs.setdefault(run, row)
    return sorted(done)


def print_mesh(image: np.ndarray, px_per_m: float, stem: str) -> Path:
    """The dark pixels (< 128) of the grey `image`, printed at `px_per_m` (px/m), as an OBJ
    (see the module's docstring) under the cache's folder `stem`-<hash of the image>;
    written once, atomically (parallel workers never read half a file)."""
    image = np.ascontiguousarray(image, dtype=np.uint8)
    key = hashlib.sha1(image.tobytes() + repr((image.shape, float(px_per_m))).encode()).hexdigest()[:12]
    folder = cache_dir() / f"{stem}-{key}"
    obj = folder / "print.obj"
    if obj.is_file():
        return obj
    folder.mkdir(parents=True, exist_ok=True)
    pitch = 1.0 / px_per_m
    lines = ["vn 0 0 -1"]
    for n, (c, r, w, h) in enumerate(black_rectangles(image)):
        x0, y0, x1, y1 = c * pitch, r * pitch, (c + w) * pitch, (r + h) * pitch
        lines += [f"v {x0!r} {y0!r} 0", f"v {x0!r} {y1!r} 0", f"v {x1!r} {y1!r} 0", f"v {x1!r} {y0!r} 0"]
        k = 4 * n
        lines += [f"f {k + 1}//1 {k + 2}//1 {k + 3}//1", f"f {k + 1}//1 {k + 3}//1 {k + 4}//1"]
    tmp = folder / f"print.obj.{os.getpid()}.{np.random.default_rng().integers(1 << 30)}"
    tmp.write_text("\n".join(lines) + "\n")
    tmp.replace(obj)
    return obj


__all__ = ["black_rectangles", "print_mesh"]
