"""Helpers shared by the benchmark scripts: timing, a table printer and JSON output."""

from __future__ import annotations

import json
import os
import platform
import time
from collections.abc import Callable
from pathlib import Path

from pegbot.blas_threads import limit_blas_threads

OUT_DIR = Path(__file__).resolve().parent.parent / "out" / "benchmarks"


def pin_one_core() -> None:
    """Run on one core, as the goals are stated (best effort), BLAS on one thread as
    `pegbot` runs it (pegbot.blas_threads)."""
    limit_blas_threads()
    try:
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    except (AttributeError, OSError):
        pass


def best_of(fn: Callable[[], object], repeat: int = 5, number: int = 1) -> tuple[object, float]:
    """`fn`'s last result and its best wall time (s) per call, `number` calls a try over
    `repeat` tries (this machine's noise only ever adds time)."""
    best, out = float("inf"), None
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        for _ in range(number):
            out = fn()
        best = min(best, (time.perf_counter() - t0) / number)
    return out, best


def best_time(fn: Callable[[], object], repeat: int = 5, number: int = 1) -> float:
    """Best wall time (s) of `number` calls of `fn`, over `repeat` tries."""
    return best_of(fn, repeat, number)[1]


def machine() -> dict:
    """The Python and Drake versions and the machine the figures were measured with."""
    from pegbot.models.drake_compat import drake_version

    return {
        "python": platform.python_version(),
        "drake": drake_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
    }


def report(name: str, rows: list[dict], extra: dict, out: Path | None = None) -> Path:
    """Print `rows` as a table and write them with `extra` as JSON; returns the path."""
    keys = list(rows[0])
    widths = [max(len(k), *(len(_fmt(r[k])) for r in rows)) for k in keys]
    print("  ".join(k.ljust(w) for k, w in zip(keys, widths, strict=True)))
    for r in rows:
        print("  ".join(_fmt(r[k]).ljust(w) for k, w in zip(keys, widths, strict=True)))
    for k, v in extra.items():
        print(f"{k}: {_fmt(v)}")
    out = out or OUT_DIR / f"{name}.json"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps({"benchmark": name, "machine": machine(), "rows": rows, **extra}, indent=2))
    print(f"wrote {out}")
    return out


def _fmt(v) -> str:
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)
