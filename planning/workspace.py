"""The reachable band: where a full insertion (standoff + depth along the axis) is
kinematically feasible within the joint limits and statically within the torque limits."""

from __future__ import annotations

import itertools
import math

import numpy as np

from pegbot.models.task import TaskSpec
from pegbot.planning.defaults import DEPTH_M, STANDOFF_M
from pegbot.planning.exceptions import InfeasiblePlanError
from pegbot.planning.insertion import HoleTarget, InsertionPlanner, InsertionRequest


def insertion_feasibility(
    planner: InsertionPlanner,
    radii_m: np.ndarray,
    heights_m: np.ndarray,
    pitch_rad: float = 0.0,
    yaw_rad: float = -math.pi / 2,
    standoff_m: float = STANDOFF_M,
    depth_m: float = DEPTH_M,
) -> np.ndarray:
    """(len(heights), len(radii)) bool: a full insertion at the hole (radius m from the yaw
    axis, height m above B), its axis pitched by `pitch_rad`, fits the joint limits and
    holds statically within the torque limits."""
    ok = np.zeros((len(heights_m), len(radii_m)), dtype=bool)
    direction = np.array(
        [
            math.cos(pitch_rad) * math.cos(yaw_rad),
            math.cos(pitch_rad) * math.sin(yaw_rad),
            math.sin(pitch_rad),
        ]
    )
    tau_lim = planner.limits.torque
    for i, z in enumerate(heights_m):
        for j, r in enumerate(radii_m):
            p = np.array([r * math.cos(yaw_rad), r * math.sin(yaw_rad), z])
            req = InsertionRequest(HoleTarget(p, direction), planner.params.home_q, standoff_m, depth_m)
            try:
                options, _ = planner.line_options(req)
            except InfeasiblePlanError:
                continue
            for q_line in (o.q_line for o in options):
                tau = np.array([planner.dyn.gravity_torque(q) for q in q_line[:: max(1, len(q_line) // 8)]])
                if np.all(np.abs(tau) <= tau_lim):
                    ok[i, j] = True
                    break
    return ok


def task_placements(task: TaskSpec | None = None) -> list[tuple[float, float, float]]:
    """The task's range (a robot's `RobotParams.task`; None: the packaged robot's) as a grid
    (lateral m, height m, yaw rad): each range's ends and middle (27 placements)."""
    task = task or TaskSpec()
    grids = [(lo, (lo + hi) / 2, hi) for lo, hi in (task.lateral_m, task.height_m, task.yaw_rad)]
    return [tuple(round(x, 12) for x in p) for p in itertools.product(*grids)]


def placement_hole_B(lateral_m: float, height_m: float, yaw_rad: float, deck_m: float):
    """The hole's mouth (m) and axis in B for a board `lateral_m` from the path with the hole
    `height_m` above the floor, turned by `yaw_rad`, the car stopped where the hole's axis
    crosses the yaw axis (B `deck_m` above the floor)."""
    p = np.array([lateral_m * math.tan(yaw_rad), -lateral_m, height_m - deck_m])
    return p, np.array([math.sin(yaw_rad), -math.cos(yaw_rad), 0.0])


def out_of_reach(planner, placements, deck_m: float) -> list[tuple[tuple, InfeasiblePlanError]]:
    """The placements (lateral m, height m, yaw rad) whose insertion `planner` (a
    VerifiedPlanner) cannot plan, each with why."""
    failed = []
    for placement in placements:
        p, axis = placement_hole_B(*placement, deck_m)
        try:
            planner.plan(p, axis)
        except InfeasiblePlanError as e:
            failed.append((tuple(placement), e))
    return failed


def plot_workspace(planner: InsertionPlanner, path, pitches=(-0.2, 0.0, 0.2)) -> dict:
    """Plot the band for each pitch with the required box (0.22-0.28 m, 0.02-0.13 m); returns
    the share of the required box that is feasible for each pitch."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    reach = float(sum(planner.params.dh.a))  # the arm stretched out (m): the map scales with it
    radii = np.linspace(0.3 * reach, 0.9 * reach, 49)
    heights = np.linspace(-0.25 * reach, 0.6 * reach, 36)
    fig, axes = plt.subplots(1, len(pitches), figsize=(4.2 * len(pitches), 4), sharey=True)
    shares = {}
    for ax, pitch in zip(np.atleast_1d(axes), pitches, strict=True):
        ok = insertion_feasibility(planner, radii, heights, pitch)
        ax.pcolormesh(radii, heights, ok, shading="nearest", cmap="Greens", vmin=-0.3, vmax=1.2)
        ax.add_patch(plt.Rectangle((0.22, 0.02), 0.06, 0.11, fill=False, ec="k", lw=1.5, ls="--"))
        box = (
            (radii[None, :] >= 0.22)
            & (radii[None, :] <= 0.28)
            & (heights[:, None] >= 0.02)
            & (heights[:, None] <= 0.13)
        )
        shares[float(pitch)] = float(ok[box].mean())
        ax.set_title(f"axis pitch {pitch:+.1f} rad: {shares[float(pitch)] * 100:.0f}% of the box")
        ax.set_xlabel("hole distance from the yaw axis (m)")
    np.atleast_1d(axes)[0].set_ylabel("hole height above B (m)")
    fig.suptitle(
        "full insertions (40 mm standoff, 25 mm deep) within joint and static torque limits; dashed: required"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return shares
