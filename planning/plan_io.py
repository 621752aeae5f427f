"""A plan as plain JSON data (SI units), written by `pegbot plan --out` and played by
`pegbot execute`, and the plot of a plan against its limits."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pegbot.models.exceptions import ModelFileError
from pegbot.models.input_files import read_input_text
from pegbot.models.servo_codec import ServoCodec
from pegbot.planning.dynamics import ArmDynamics
from pegbot.planning.exceptions import PlanningError
from pegbot.planning.insertion import Plan
from pegbot.planning.servo_frames import ServoFrames
from pegbot.planning.verification import VerificationReport

PLAN_FORMAT = "pegbot-plan/2"  # 2: the servo frames as PCA9685 counts
SAMPLE_RATE_HZ = 100.0


def plan_to_json(
    plan: Plan,
    report: VerificationReport,
    frames: ServoFrames,
    codec: ServoCodec,
    dynamics: ArmDynamics,
    clearance_m: float,
    rate_hz: float = SAMPLE_RATE_HZ,
    execution=None,
) -> dict:
    """The plan, its verification, its samples (t s, q rad, qd rad/s, qdd rad/s^2, tau N m)
    and the servo frames it was verified with: PCA9685 counts per channel at the frame rate,
    with the codec (tick and calibrations) that gives them their meaning. `clearance_m` is
    the peg's room in the hole ("hole_clearance_m"); `execution` (an ExecutionCheck) gives
    "clearance_m" (the arm's other bodies to the board), "margin_m", "peg_stray_m" and
    "path_stray_m" (the foreseen path's in the hole; None without it)."""
    t, q, qd, qdd = plan.sample(rate_hz)
    tau = dynamics.inverse_dynamics_along(q, qd, qdd)
    return {
        "format": PLAN_FORMAT,
        "feasible": report.passed,
        "duration_s": plan.duration,
        "phases": plan.phase_table(),
        "branch": plan.branch,
        "phi_rad": plan.phi,
        "hole": {"p_BH": plan.hole.p_BH.tolist(), "axis_B": plan.hole.axis_B.tolist()},
        "standoff_m": plan.standoff_m,
        "depth_m": plan.depth_m,
        "limits": {k: v.tolist() for k, v in report.limits.items()},
        "peak_ratio": report.peak_ratio,
        "insertion_deviation_m": report.insertion_deviation_m,
        "quantisation_error_m": frames.insertion_error_m,
        "hole_clearance_m": clearance_m,
        "clearance_m": None if execution is None else execution.clearance_m,
        "margin_m": None if execution is None else execution.margin_m,
        "peg_stray_m": None if execution is None else execution.peg_stray_m,
        "path_stray_m": None if execution is None else execution.path_stray_m,
        "verification": report.to_json(),
        "samples": {
            "t": t.tolist(),
            "q": q.tolist(),
            "qd": qd.tolist(),
            "qdd": qdd.tolist(),
            "tau": tau.tolist(),
        },
        "servo_frames": {
            "rate_hz": codec.frame_hz,
            "t": frames.t.tolist(),
            "channels": [int(c) for c in codec.channels],
            "counts": [list(codec.to_channels(c)) for c in frames.counts],
            "codec": codec.describe(),
        },
    }


@dataclass(frozen=True)
class PlanSamples:
    """A plan read back from its JSON file."""

    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    phases: list[dict]
    feasible: bool
    frame_t: np.ndarray  # (M,) s, the servo frames' times
    frame_counts: np.ndarray  # (M, 4) PCA9685 counts, joint order
    codec: dict  # ServoCodec.describe() of the codec the frames were made with
    data: dict

    def q_at(self, t: np.ndarray) -> np.ndarray:
        """Joint angles (rad) at times t (s), linearly interpolated between samples."""
        t = np.clip(np.asarray(t, dtype=float), self.t[0], self.t[-1])
        return np.stack([np.interp(t, self.t, self.q[:, j]) for j in range(self.q.shape[1])], axis=-1)


class PlanFileError(PlanningError):
    """A plan file cannot be read or is not a pegbot plan."""

    def __init__(self, path: Path | str, reason: str):
        self.path = Path(path)
        super().__init__(f"{path}: {reason}")


def load_plan(path: Path | str) -> PlanSamples:
    """Read a plan written by `pegbot plan --out`."""
    try:
        data = json.loads(read_input_text(path))
    except ModelFileError as e:
        raise PlanFileError(path, e.reason) from None
    except json.JSONDecodeError as e:
        raise PlanFileError(path, f"not JSON: {e}") from None
    except RecursionError:
        raise PlanFileError(path, "not a pegbot plan: JSON nested too deep") from None
    fmt = data.get("format") if isinstance(data, dict) else None
    if isinstance(fmt, str) and fmt.startswith("pegbot-plan/") and fmt != PLAN_FORMAT:
        raise PlanFileError(
            path,
            f"written in plan format {fmt!r}, this pegbot reads {PLAN_FORMAT!r} (servo frames as "
            "PCA9685 counts): plan it again with `pegbot plan --out`",
        )
    if fmt != PLAN_FORMAT:
        raise PlanFileError(path, f"not a pegbot plan (expected format {PLAN_FORMAT!r})")
    try:
        s = data["samples"]
        t, q, qd = (np.asarray(s[k], dtype=float) for k in ("t", "q", "qd"))
    except (KeyError, TypeError, ValueError) as e:
        raise PlanFileError(path, f"bad samples: {e}") from None
    if t.ndim != 1 or q.shape != (t.size, 4) or qd.shape != q.shape or t.size < 2:
        raise PlanFileError(path, f"samples must be t (N,), q and qd (N, 4); got {t.shape}, {q.shape}")
    if not (np.all(np.isfinite(q)) and np.all(np.diff(t) > 0)):
        raise PlanFileError(path, "samples must be finite with increasing times")
    try:
        f = data["servo_frames"]
        ft = np.asarray(f["t"], dtype=float)
        counts = np.asarray(f["counts"])
        channels = [int(c) for c in f["channels"]]
        codec = dict(f["codec"])
    except (KeyError, TypeError, ValueError) as e:
        raise PlanFileError(path, f"bad servo frames: {e}") from None
    if ft.ndim != 1 or ft.size < 1 or counts.shape != (ft.size, 4) or counts.dtype.kind not in "iu":
        raise PlanFileError(
            path, f"servo frames must be t (M,) and integer counts (M, 4); got {counts.shape}"
        )
    if not np.all(np.diff(ft) > 0):
        raise PlanFileError(path, "servo frame times must increase")
    if sorted(channels) != list(range(4)):
        raise PlanFileError(path, f"servo frame channels must be 0-3 in some order, got {channels}")
    phases, feasible = list(data.get("phases", [])), bool(data.get("feasible", False))
    return PlanSamples(t, q, qd, phases, feasible, ft, counts[:, channels].astype(int), codec, data)


def plot_plan(data: dict, path: Path | str, names: tuple[str, ...]) -> None:
    """q, qd and tau against their limits, phases shaded; written as PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    s = data["samples"]
    t = np.asarray(s["t"])
    series = [
        ("q (rad)", np.asarray(s["q"]), None),
        ("qd (rad/s)", np.asarray(s["qd"]), data["limits"]["velocity"]),
        ("tau (N m)", np.asarray(s["tau"]), data["limits"]["torque"]),
    ]
    fig, axes = plt.subplots(3, 1, figsize=(9, 8), sharex=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for ax, (label, y, lim) in zip(axes, series, strict=True):
        for k, ph in enumerate(data["phases"]):
            ax.axvspan(ph["t_start"], ph["t_end"], color="0.9" if k % 2 else "0.97", lw=0)
        for j in range(y.shape[1]):
            ax.plot(t, y[:, j], color=colours[j], label=names[j])
            if lim is not None:
                ax.axhline(lim[j], color=colours[j], ls="--", lw=0.8)
                ax.axhline(-lim[j], color=colours[j], ls="--", lw=0.8)
        ax.set_ylabel(label)
        ax.grid(alpha=0.3)
    for ph in data["phases"]:
        axes[0].text(
            0.5 * (ph["t_start"] + ph["t_end"]), axes[0].get_ylim()[1], ph["name"], ha="center", va="bottom"
        )
    axes[0].legend(loc="lower right", ncol=4, fontsize=8)
    axes[-1].set_xlabel("t (s)")
    ratio = data["peak_ratio"]
    fig.suptitle(
        f"insertion plan: {data['duration_s']:.2f} s, peak/limit: velocity {ratio['velocity']:.2f}, "
        f"torque {ratio['torque']:.2f} (dashed: limits)",
        y=0.995,
    )
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
