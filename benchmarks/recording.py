"""Cost of recording a run, per camera frame (colour 640x480 BGR and aligned depth): into
the MCAP recording (`--record`: CDR, zstd chunks, camera info) and into the Rerun viewer's
file (`--viz-save`); against, in the same run, what the simulated camera takes to give that
frame (render, noise, depth), the reference. The goal: saving costs at most 2 ms a frame.
Writes out/benchmarks/recording.json.

Usage: python -m benchmarks.recording [--frames 60]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from benchmarks._common import report
from pegbot.models import load_robot_params
from pegbot.models.depth import z16_counts
from pegbot.models.scenario import Scenario

GOAL_MS = 2.0


def sim_frames(params, n: int):
    """`n` frames of the simulated camera as the car drives (and the time each took, s)."""
    from pegbot.robot_io.sim.station import SimulatedStation

    station = SimulatedStation(params, Scenario())
    station.command_base(0.2)
    frames, took = [], []
    for _ in range(n):
        station.wait(1.0 / params.camera.frame_rate_hz)
        t0 = time.perf_counter()
        f = station.read_frame()
        _ = f.depth_m
        took.append(time.perf_counter() - t0)
        frames.append(f)
    station.close()
    return frames, took


def per_frame(sink_factory, frames, unit: float, repeat: int) -> tuple[float, int]:
    """Seconds per frame of handing `frames` to a fresh sink (their depth's conversion to
    counts and the sink's closing included), best of `repeat` passes, and the output's size
    (bytes)."""
    best, size = float("inf"), 0
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as d:
            sink, path = sink_factory(Path(d))
            t0 = time.perf_counter()
            for f in frames:
                sink.frame(f, z16_counts(f.depth_m, unit))
            sink.close()
            best = min(best, (time.perf_counter() - t0) / len(frames))
            size = path.stat().st_size
    return best, size


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60, help="frames per pass (count)")
    ap.add_argument("--repeat", type=int, default=3, help="passes; the best counts (count)")
    ap.add_argument("--out", type=Path, help="JSON output path")
    args = ap.parse_args(argv)
    params = load_robot_params()  # the packaged robot as drawn
    frames, took = sim_frames(params, args.frames)
    reference = float(np.median(took))
    unit = params.camera.depth_unit_m

    from pegbot.recording.rerun_view import RerunView
    from pegbot.recording.station import RunRecorder

    def mcap(d):
        r = RunRecorder(d / "run.mcap", params)
        return r, d / "run.mcap"

    def rrd(d):
        v = RerunView(params, d / "run.rrd")
        return v, d / "run.rrd"

    rows = [
        {
            "what": "simulated camera frame (reference)",
            "ms_per_frame": 1e3 * reference,
            "vs_reference": 1.0,
            "mb_per_frame": None,
        }
    ]
    for name, factory in (("MCAP recording (--record)", mcap), ("Rerun file (--viz-save)", rrd)):
        s, size = per_frame(factory, frames, unit, args.repeat)
        rows.append(
            {
                "what": name,
                "ms_per_frame": 1e3 * s,
                "vs_reference": s / reference,
                "mb_per_frame": size / len(frames) / 1e6,
                "within_goal": 1e3 * s <= GOAL_MS,
            }
        )
    report(
        "recording",
        rows,
        {"goal_ms": GOAL_MS, "frames": args.frames, "size_px": list(frames[0].color.shape)},
        args.out,
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
