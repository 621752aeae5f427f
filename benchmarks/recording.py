"""Cost of recording a run, per camera frame (colour 640x480 BGR and aligned depth): into
the MCAP recording (`--record`: CDR, zstd chunks, camera info) and into the Rerun viewer's
file (`--viz-save`); against, in the same run, what the simulated camera takes to give that
frame (render, noise, depth), the reference and the pace the frames are handed over at.
Each is timed in the run's thread (what the mission waits for; the writers compress and
write in threads of their own meanwhile) and with what is left for the closing. The goal:
saving costs the run at most 2 ms a frame.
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
from pegbot.models.scenario import Scenario

GOAL_MS = 2.0


def sim_frames(params, n: int):
    """`n` frames of the simulated camera as the car drives (and the time each took, s)."""
    from pegbot.stations import open_station

    frames, took = [], []
    with open_station(params, "sim", scenario=Scenario()) as station:
        station.command_base(0.2)
        for _ in range(n):
            station.wait(1.0 / params.camera.frame_rate_hz)
            t0 = time.perf_counter()
            f = station.read_frame()
            _ = f.depth_m
            took.append(time.perf_counter() - t0)
            frames.append(f)
    return frames, took


def per_frame(tap_factory, frames, repeat: int, pace_s: float) -> tuple[float, float, int]:
    """Seconds per frame that handing `frames` to a fresh RunTap with one sink, one every
    `pace_s` (s, the camera's own pace), costs the run's thread (the depth's conversion to
    counts included; the sink works on a thread of its own), and with what is left at the
    closing, best of `repeat` passes; and the output's size (bytes)."""
    best_run = best_all = float("inf")
    size = 0
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as d:
            sink, path = tap_factory(Path(d))
            spent = 0.0
            for f in frames:
                t = time.perf_counter()
                sink.frame(f)
                spent += time.perf_counter() - t
                time.sleep(pace_s)  # the camera's next frame: the writer's thread works meanwhile
            t = time.perf_counter()
            sink.close()
            closing = time.perf_counter() - t
            best_run = min(best_run, spent / len(frames))
            best_all = min(best_all, (spent + closing) / len(frames))
            size = path.stat().st_size
    return best_run, best_all, size


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60, help="frames per pass (count)")
    ap.add_argument("--repeat", type=int, default=3, help="passes; the best counts (count)")
    ap.add_argument("--out", type=Path, help="JSON output path")
    args = ap.parse_args(argv)
    params = load_robot_params()  # the packaged robot as drawn
    frames, took = sim_frames(params, args.frames)
    reference = float(np.median(took))

    from pegbot.recording.rerun_view import RerunView
    from pegbot.recording.tap import RunRecorder, RunTap

    def mcap(d):
        return RunTap(params, [RunRecorder(d / "run.mcap", params)]), d / "run.mcap"

    def rrd(d):
        return RunTap(params, [RerunView(params, d / "run.rrd")]), d / "run.rrd"

    rows = [
        {
            "what": "simulated camera frame (reference)",
            "run_ms_per_frame": 1e3 * reference,
            "with_writer_ms": None,
            "run_vs_reference": 1.0,
            "mb_per_frame": None,
        }
    ]
    for name, factory in (("MCAP recording (--record)", mcap), ("Rerun file (--viz-save)", rrd)):
        run_s, all_s, size = per_frame(factory, frames, args.repeat, reference)
        rows.append(
            {
                "what": name,
                "run_ms_per_frame": 1e3 * run_s,
                "with_writer_ms": 1e3 * all_s,
                "run_vs_reference": run_s / reference,
                "mb_per_frame": size / len(frames) / 1e6,
                "within_goal": 1e3 * run_s <= GOAL_MS,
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
