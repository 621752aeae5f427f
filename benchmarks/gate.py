"""The regression gate: each benchmark figure beside its goal and the reference's figure
(benchmarks/reference.json: a commit's figures with the time of a fixed calibration loop
measured with them), the reference scaled by this machine's calibration loop now, so that
a figure more than SLOWER_SHARE worse than the reference's says so. Reads the figures
`make bench` just wrote (out/benchmarks/NAME.json); writes out/benchmarks/gate.json.

Usage: python -m benchmarks.gate [--strict]           # after make bench's benchmarks
       python -m benchmarks.gate --record COMMIT      # these figures become the reference
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from benchmarks._common import OUT_DIR, limit_blas_threads, machine

REFERENCE = Path(__file__).resolve().parent / "reference.json"
SLOWER_SHARE = 0.20  # a figure this much worse than the scaled reference's is flagged
CALIBRATION_REPEATS = 5


@dataclass(frozen=True)
class Figure:
    """One figure: its benchmark's JSON (`benchmark`), where in it (`key`; `row:N:KEY` for a
    row's field), its unit, its goal (None: none set) and whether more is better."""

    name: str
    benchmark: str
    key: str
    unit: str
    goal: float | None = None
    higher_is_better: bool = False

    def read(self, folder: Path) -> float | None:
        path = folder / f"{self.benchmark}.json"
        if not path.is_file():
            return None
        data = json.loads(path.read_text())
        if self.key.startswith("row:"):
            _, i, key = self.key.split(":")
            rows = data.get("rows", [])
            return float(rows[int(i)][key]) if len(rows) > int(i) and key in rows[int(i)] else None
        value = data.get(self.key)
        return None if value is None else float(value)


FIGURES = (
    Figure("plan + verify, median", "planning", "median_plan_plus_verify_ms", "ms", 15.0),
    Figure("whole verified plan, median", "planning", "median_verified_plan_ms", "ms"),
    Figure("servo frames on their foreseen path, median", "planning", "median_frames_ms", "ms"),
    Figure("colour + depth frame, best engine", "station", "ms_per_frame_best", "ms", 15.0),
    Figure(
        "station with the camera, best engine",
        "station",
        "realtime_with_camera_best",
        "x real time",
        1.5,
        True,
    ),
    Figure("target detection, median", "perception", "row:0:ms_median", "ms", 5.0),
    Figure("target detection with the peg in view", "perception", "peg_in_view_ms_median", "ms"),
    Figure("a sweep's episode after the first, median", "sweep", "later_episode_median_s", "s"),
)


def calibration_loop_s() -> float:
    """The best of CALIBRATION_REPEATS runs (s) of a fixed mix of what the benchmarks do:
    small numpy products and element-wise arithmetic, and plain Python arithmetic."""
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(60, 3)), rng.normal(size=(3, 4000))
    q = rng.normal(size=(600, 4))
    best = float("inf")
    for _ in range(CALIBRATION_REPEATS):
        t0 = time.perf_counter()
        for _ in range(200):
            d = a @ b
            np.count_nonzero(np.abs(d) < 0.5, axis=1)
            np.stack([np.cos(q[:, 0]) * np.sin(q[:, 1]), np.sin(q[:, 2]), np.cos(q[:, 3])], axis=-1)
        x = 0.0
        for i in range(200_000):
            x += (i % 7) * 0.5
        best = min(best, time.perf_counter() - t0)
    return best


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--strict", action="store_true", help="exit 1 when a figure is flagged")
    ap.add_argument(
        "--record", metavar="COMMIT", help="make these figures the reference, naming their commit"
    )
    ap.add_argument("--figures", type=Path, default=OUT_DIR, help="the benchmarks' JSON folder")
    args = ap.parse_args(argv)
    limit_blas_threads()
    now_cal = calibration_loop_s()
    figures = {f.name: f.read(args.figures) for f in FIGURES}
    if args.record:
        REFERENCE.write_text(
            json.dumps(
                {"commit": args.record, "machine": machine(), "calibration_s": now_cal, "figures": figures},
                indent=2,
            )
            + "\n"
        )
        print(f"wrote {REFERENCE}: the figures of {args.record}, calibration loop {now_cal * 1e3:.1f} ms")
        return 0
    ref = (
        json.loads(REFERENCE.read_text())
        if REFERENCE.is_file()
        else {"figures": {}, "calibration_s": now_cal}
    )
    scale = now_cal / ref["calibration_s"]  # this machine now against the reference's day
    rows, flagged = [], []
    for f in FIGURES:
        mine, theirs = figures[f.name], ref["figures"].get(f.name)
        scaled = None if theirs is None else (theirs / scale if f.higher_is_better else theirs * scale)
        worse = None
        if mine is not None and scaled is not None:
            worse = (scaled / mine - 1.0) if f.higher_is_better else (mine / scaled - 1.0)
        met = (
            None
            if f.goal is None or mine is None
            else (mine >= f.goal if f.higher_is_better else mine <= f.goal)
        )
        row = {
            "figure": f.name,
            "unit": f.unit,
            "goal": f.goal,
            "now": mine,
            "reference": scaled,
            "worse_share": worse,
            "goal_met": met,
        }
        rows.append(row)
        if worse is not None and worse > SLOWER_SHARE:
            flagged.append(row)
    print(f"reference: {ref.get('commit', 'none')} (scaled by this machine's calibration loop: x{scale:.3f})")
    for f, r in zip(FIGURES, rows, strict=True):
        note = "" if r["worse_share"] is None else f"{r['worse_share'] * 100:+.0f}%"
        if r in flagged:
            note += f"  SLOWER than the reference by more than {SLOWER_SHARE:.0%}"
        goal = "—" if f.goal is None else f"{'≥' if f.higher_is_better else '≤'} {f.goal:g}"
        print(
            f"{f.name:<46} {_show(r['now']):>9} {f.unit:<12} goal {goal:<7} "
            f"reference {_show(r['reference']):>9}  {note}"
        )
    out = args.figures / "gate.json"
    out.write_text(
        json.dumps(
            {"machine": machine(), "reference": ref.get("commit"), "scale": scale, "rows": rows}, indent=2
        )
    )
    print(f"wrote {out}")
    return 1 if flagged and args.strict else 0


def _show(v) -> str:
    return "—" if v is None else f"{v:.4g}"


if __name__ == "__main__":
    sys.exit(main())
