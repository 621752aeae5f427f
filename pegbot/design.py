"""The arm's design before it is built (the seed's "Arm Design"): candidate link lengths,
each made into an arm of the packaged kind (`pegbot model new`'s), planned and verified over
the task's board placements. Lengths in m, masses in kg, voltages in V, torques as shares of
the stall torque.
"""

from __future__ import annotations

import json
import re
import shutil
import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pegbot.exceptions import NewArmError
from pegbot.models import RobotParams, load_robot_params
from pegbot.models.arm_design import ArmDesign, write_arm
from pegbot.models.exceptions import ParameterError
from pegbot.models.params import robot_name_from
from pegbot.planning.exceptions import InfeasiblePlanError, PlanningError
from pegbot.planning.search_pose import search_pose
from pegbot.planning.workspace import placement_hole_B, task_placements


def placements(task=None) -> list[tuple[float, float, float]]:
    """The grid of (lateral m, height m, yaw rad) every candidate is planned for: the
    task's range (a TaskSpec; None: the packaged robot's), its ends and middles
    (`task_placements`)."""
    return task_placements(task)


def write_new_arm(
    design: ArmDesign,
    out: Path,
    reference: RobotParams,
    search_tilts_rad,
    supply_voltage_v: float | None = None,
) -> tuple[RobotParams, float]:
    """Write `design`'s robot.toml, arm.urdf and car.urdf into `out` (made, each file moved
    in once the whole arm loads), its search pose found by `search_pose` against
    `reference` (and, given, the servos' supply voltage, V); its params and the search
    pose's view margin (px). NewArmError when no search pose sees the task's range."""
    made = not out.exists()
    out.mkdir(parents=True, exist_ok=True)
    try:
        with tempfile.TemporaryDirectory(dir=out, prefix=".new-arm-") as tmp:
            toml, _ = write_arm(design, Path(tmp))
            name_robot(toml, robot_name_from(out.resolve().name))
            try:
                drawn = load_robot_params(toml)
            except ParameterError as e:
                reason = e.reason.split(":")[0]
                raise NewArmError(
                    f"a {list(design.a_m)} m arm cannot be made: its {e.key} would be out of range "
                    f"({reason}; --a and --d1 are in metres)"
                ) from None
            try:
                home, view_px = search_pose(drawn, reference, search_tilts_rad)
            except PlanningError as e:
                raise NewArmError(f"a {list(design.a_m)} m arm: {e}") from None
            pose = "[" + ", ".join(repr(float(x)) for x in home) + "]"
            text = re.sub(
                r"^(home_q|park_q) = \[.*\]$",
                lambda m: f"{m.group(1)} = {pose}",
                toml.read_text(),
                flags=re.M,
            )
            if supply_voltage_v is not None:
                text = re.sub(
                    r"^supply_voltage_v = .*$", f"supply_voltage_v = {supply_voltage_v:g}", text, flags=re.M
                )
            toml.write_text(text)
            load_robot_params(toml)  # what is written loads, or nothing is
            for name in ("arm.urdf", "car.urdf", "robot.toml"):
                shutil.move(str(Path(tmp) / name), str(out / name))
    except BaseException:
        if made and not any(out.iterdir()):
            out.rmdir()  # nothing written: no folder left behind either
        raise
    return load_robot_params(out / "robot.toml"), view_px


def name_robot(toml: Path, name: str) -> None:
    """Give the robot.toml at `toml` a `[robot] name` (whose calibrations are whose), before
    its first table."""
    lines = toml.read_text().splitlines(keepends=True)
    first = next(i for i, line in enumerate(lines) if line.startswith("["))
    table = [
        "[robot]\n",
        f"name = {json.dumps(name)}  # its calibrations: ~/.config/pegbot/calibration/{name}/\n",
        "\n",
    ]
    toml.write_text("".join(lines[:first] + table + lines[first:]))


@dataclass(frozen=True)
class DesignTask:
    """One candidate to evaluate (picklable for a worker process)."""

    a_m: tuple[float, float, float]
    d1_m: float
    supply_voltage_v: float | None
    reference_file: str | None
    search_tilts_rad: tuple[float, ...]


def evaluate_candidate(task: DesignTask) -> dict:
    """A candidate's record: the share of the placements whose insertion plans and
    verifies (reach_share), the largest share of the stall torque any joint needs over
    them (torque_share_max; for a placement that fails on torque, its holding torque at
    full depth), its mass (kg), its search pose's view margin (px; None: no search pose
    sees the task's range, and it reaches none), and each failing placement with the
    planner's reason."""
    from pegbot.planning.planner import VerifiedPlanner

    design = ArmDesign(task.a_m, task.d1_m)
    reference = load_robot_params(task.reference_file)
    record = {"a_m": list(task.a_m), "mass_kg": design.mass_kg()}
    with tempfile.TemporaryDirectory(prefix="pegbot-design-") as tmp:
        try:
            params, view_px = write_new_arm(
                design, Path(tmp), reference, task.search_tilts_rad, task.supply_voltage_v
            )
        except NewArmError as e:  # it could not search for the board: it reaches none
            return {
                **record,
                "reach_share": 0.0,
                "torque_share_max": None,
                "search_view_margin_px": None,
                "limited_by": [{"constraint": "search_view", "reason": str(e)}],
            }
        planner = VerifiedPlanner(params)
        stall = params.servo.stall_torque()
        deck = float(params.p_CarB[2])
        ok, shares, limited = 0, [], []
        for placement in placements(params.task):
            p, axis = placement_hole_B(*placement, deck)
            try:
                vp = planner.plan(p, axis)
            except InfeasiblePlanError as e:
                limited.append({"placement": list(placement), "constraint": e.constraint, "reason": str(e)})
                share = _holding_share(planner, p, axis, stall)
                if share is not None and e.constraint == "torque":
                    shares.append(share)
                continue
            ok += 1
            shares.append(float(np.max(vp.report.torque_peak_nm) / stall))
    n = len(placements(params.task))
    return {
        **record,
        "reach_share": ok / n,
        "torque_share_max": max(shares) if shares else None,
        "search_view_margin_px": view_px,
        "limited_by": limited,
    }


def _holding_share(planner, p_BH, axis_B, stall_nm: float) -> float | None:
    """The largest share of the stall torque a joint needs to hold the peg at full depth
    (None where no pose reaches it)."""
    from pegbot.planning.insertion import HoleTarget, InsertionRequest

    request = InsertionRequest(HoleTarget.make(p_BH, axis_B), planner.params.home_q)
    try:
        options, _ = planner.planner.line_options(request)
    except InfeasiblePlanError:
        return None
    if not options:
        return None
    tau = [np.abs(planner.dynamics.gravity_torque(o.q_line[-1])).max() for o in options]
    return float(min(tau) / stall_nm)


def best_candidate(candidates: list[dict], usable_torque_fraction: float) -> dict | None:
    """The lightest candidate that plans every placement within the usable torque (None
    when none does)."""
    good = [
        c
        for c in candidates
        if c["reach_share"] >= 1.0
        and c["torque_share_max"] is not None
        and c["torque_share_max"] <= usable_torque_fraction + 1e-12
    ]
    return min(good, key=lambda c: c["mass_kg"]) if good else None


def plot_design(
    candidates: list[dict], a4_m: float, path: Path, usable_torque_fraction: float, best: dict | None = None
) -> None:
    """`design_figure` written to PNG at `path`."""
    import matplotlib.pyplot as plt

    fig = design_figure(candidates, a4_m, usable_torque_fraction, best)
    fig.savefig(path, dpi=100)
    plt.close(fig)


def design_figure(
    candidates: list[dict], a4_m: float, usable_torque_fraction: float, best: dict | None = None
):
    """Reach share and torque share over a2 x a3 (for the candidates with this a4): each
    cell's value written in it, the usable torque drawn on the torque panel (its colour bar
    and a contour), and the best arm (`best`, when it has this a4) ringed on both."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [c for c in candidates if abs(c["a_m"][2] - a4_m) < 1e-12]
    a2 = sorted({c["a_m"][0] for c in rows})
    a3 = sorted({c["a_m"][1] for c in rows})
    reach = np.full((len(a3), len(a2)), np.nan)
    torque = np.full((len(a3), len(a2)), np.nan)
    for c in rows:
        i, j = a3.index(c["a_m"][1]), a2.index(c["a_m"][0])
        reach[i, j] = c["reach_share"]
        torque[i, j] = np.nan if c["torque_share_max"] is None else c["torque_share_max"]
    x_mm, y_mm = np.array(a2) * 1000, np.array(a3) * 1000
    fig, axes = plt.subplots(1, 2, figsize=(11, 4.6))
    panels = (
        (axes[0], reach, "share of the placements planned and verified", "Greens", 1.0),
        (axes[1], torque, "largest share of the stall torque", "Reds", 1.2),
    )
    for ax, data, title, cmap, vmax in panels:
        mesh = ax.pcolormesh(x_mm, y_mm, data, shading="nearest", cmap=cmap, vmin=0, vmax=vmax)
        bar = fig.colorbar(mesh, ax=ax)
        for i, j in np.ndindex(data.shape):
            value = "n/a" if np.isnan(data[i, j]) else f"{data[i, j]:.2f}"
            dark = not np.isnan(data[i, j]) and data[i, j] > 0.6 * vmax
            ax.text(
                x_mm[j],
                y_mm[i],
                value,
                ha="center",
                va="center",
                fontsize=8,
                color="white" if dark else "black",
            )
        ax.set_title(title, fontsize=10)
        ax.set_xlabel("a2, shoulder to elbow (mm)")
        ax.set_ylabel("a3, elbow to wrist (mm)")
        ax.set_xticks(x_mm, [f"{v:.0f}" for v in x_mm])
        ax.set_yticks(y_mm, [f"{v:.0f}" for v in y_mm])
        if ax is axes[1]:
            bar.ax.axhline(usable_torque_fraction, color="black", linewidth=2)
            bar.set_label(f"black line: usable share ({usable_torque_fraction:g})")
            if len(x_mm) > 1 and len(y_mm) > 1 and np.isfinite(torque).sum() >= 4:
                ax.contour(
                    x_mm, y_mm, torque, levels=[usable_torque_fraction], colors="black", linewidths=1.5
                )
        if best is not None and abs(best["a_m"][2] - a4_m) < 1e-12:
            ax.plot(
                best["a_m"][0] * 1000, best["a_m"][1] * 1000, "o", ms=26, mfc="none", mec="tab:blue", mew=2.5
            )
    best_words = (
        "no candidate plans every placement within the usable torque"
        if best is None
        else f"best (ringed): a2 {best['a_m'][0] * 1000:.0f} mm, a3 {best['a_m'][1] * 1000:.0f} mm, "
        f"{best['mass_kg']:.3f} kg"
    )
    fig.suptitle(
        f"arm candidates with a4 = {a4_m * 1000:.1f} mm; usable torque {usable_torque_fraction:g} "
        f"of stall; {best_words}",
        fontsize=10,
    )
    fig.tight_layout()
    return fig
