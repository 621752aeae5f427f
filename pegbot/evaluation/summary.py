"""An evaluation's summary: the success rate with its Wilson interval, failures by kind,
errors (m), the visual approach's times (s), memory and the versions it ran on."""

from __future__ import annotations

import re
from collections import Counter

import numpy as np

from pegbot.evaluation.episodes import EvalSpec


def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """The Wilson score interval (at `confidence`) of a success rate k/n (scipy's)."""
    if n == 0:
        return (0.0, 1.0)
    from scipy.stats import binomtest

    ci = binomtest(k, n).proportion_ci(confidence_level=confidence, method="wilson")
    return (float(ci.low), float(ci.high))


def failure_kind(reason: str | None) -> str:
    """A failure's reason with its numbers replaced by N, so that like failures count
    together ("lateral error N mm beyond the N mm clearance"); each episode keeps its own."""
    return re.sub(r"(?<![A-Za-z_\d])-?\d+(\.\d+)?", "N", reason or "unknown")


VISUAL_GOAL_S = 2.0  # the visual approach should converge within this (sim time)


def _visual_time(r: dict) -> float | None:
    """An episode's visual approach time (s; "servo_time_s" in records made before 0.2)."""
    return r.get("visual_time_s", r.get("servo_time_s"))


def _visual_times(results: list[dict]) -> dict | None:
    """The visual approach's durations (s of simulated time): median, largest, and the
    share of the episodes that ran it within VISUAL_GOAL_S."""
    t = np.array([_visual_time(r) for r in results if _visual_time(r) is not None])
    if t.size == 0:
        return None
    return {
        "median": float(np.median(t)),
        "max": float(t.max()),
        "share_within_goal": float(np.mean(t <= VISUAL_GOAL_S)),
        "goal_s": VISUAL_GOAL_S,
    }


def _wall_gaps(results: list[dict]) -> dict | None:
    """The peg's smallest gap to the hole's wall in each episode it entered the hole (m, the
    judge's truth): the smallest, the 5th percentile and the median over the episodes."""
    g = np.array([r["wall_gap_m"] for r in results if r.get("wall_gap_m") is not None])
    if g.size == 0:
        return None
    return {
        "min": float(g.min()),
        "p05": float(np.percentile(g, 5)),
        "median": float(np.median(g)),
        "episodes": int(g.size),
    }


def versions() -> dict:
    """What a sweep ran on (its figures depend on each): the pegbot version and commit, the
    Python, Drake and the machine."""
    from pegbot.provenance import provenance

    return provenance()


def summarize(spec: EvalSpec, results: list[dict], wall_time_s: float) -> dict:
    k = sum(r["success"] for r in results)
    n = len(results)
    return {
        "episodes": n,
        "successes": k,
        "success_rate": k / n if n else 0.0,
        "ci95": list(wilson_interval(k, n)),
        "failures": dict(Counter(failure_kind(r["reason"]) for r in results if not r["success"])),
        "errors_m": {
            "hole_estimate": [
                r["hole_estimate_error_m"] for r in results if r["hole_estimate_error_m"] is not None
            ],
            "insertion": [r["insertion_error_m"] for r in results if r["insertion_error_m"] is not None],
        },
        "visual_time_s": _visual_times(results),
        "wall_gap_m": _wall_gaps(results),
        "wall_time_s": wall_time_s,
        # the largest resident memory any worker reached (MiB), at the end of its episodes
        "peak_rss_mb": max((r.get("peak_rss_mb") or 0.0 for r in results), default=None),
        # worker processes that died under an episode (each of its episodes then ran again)
        "worker_deaths": sum(r.get("worker_deaths") or 0 for r in results),
        "approach": spec.approach,
        "seed": spec.seed,
        "joint_offset_max_rad": spec.joint_offset_max_rad,
        "camera_offset_max_m": spec.camera_offset_max_m,
        "camera_rotation_max_rad": spec.camera_rotation_max_rad,
        "calibrate": spec.calibrate,
        "firmware": spec.firmware,
        "fault_rate": spec.fault_rate,
        "versions": versions(),
        "episodes_detail": results,
    }
