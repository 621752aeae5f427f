"""The gravity droop foreseen: where a bus-servo arm's peg really is once its servos hold
the plan's dwell, with the command led by the droop the model foresees and without.

A servo's P loop holds its joint short of the goal by the holding torque over the loop's
stiffness (robot.toml servo.stiffness_nm_per_rad: the STS3215's 14 N m/rad at LeRobot's
P 16). Each placement round the arm (the hole 0.30-0.34 m from its yaw axis, up to 0.3 rad
either side of ahead and 0.08-0.12 m above its base, facing it: where the SO-101 inserts a
level peg; nearer or lower a joint limit stops it) gets a verified plan;
its servo frames are played on the simulated servos (no camera; the play the host's model
assumes) twice:
as planned, each command led by the model's torque over the stiffness, and made again
without the lead. It reports, at the end of the dwell, how far the executed peg's tip lies
from the plan's (mm): the lead's whole point is that a model foresees what a policy would
have to learn.

Usage: python -m benchmarks.droop [--robot lekiwi] [--out FILE]
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np

from benchmarks._common import report
from pegbot.models.robot_folders import load_robot
from pegbot.models.scenario import Flaws, Scenario, TargetPlacement
from pegbot.planning.exceptions import PlanningError
from pegbot.planning.planner import VerifiedPlanner
from pegbot.planning.servo_frames import ServoQuantizer
from pegbot.robot_io.sim import ports
from pegbot.robot_io.sim.simulated import build_sim_diagram, make_simulator

STEP_S = 0.002  # the simulation's step between frames (s)
GOAL_M = 0.0005  # the issue's: the executed tip within 0.5 mm of the plan with the lead
DISTANCE_M = (0.30, 0.32, 0.34)  # the hole's mouth from the arm's yaw axis
AZIMUTH_RAD = (-0.3, 0.0, 0.3)  # about the yaw axis from ahead
ABOVE_B_M = (0.08, 0.10, 0.12)  # the hole above the arm's base frame B


def placements(params):
    """Holes round the arm's yaw axis (the base at the world's origin), each facing it:
    its axis radial, as a 4-joint arm can point (a holonomic base puts it there)."""
    p_CarB = np.asarray(params.p_CarB, dtype=float)
    for d in DISTANCE_M:
        for theta in AZIMUTH_RAD:
            for z in ABOVE_B_M:
                # TargetPlacement's yaw: the axis (sin yaw, -cos yaw) along (cos theta, sin theta)
                yield TargetPlacement(
                    x=p_CarB[0] + d * np.cos(theta),
                    lateral=-d * np.sin(theta),
                    height=p_CarB[2] + z,
                    yaw=theta + np.pi / 2,
                )


def tip_at_dwell(params, scenario, frames, t_end: float) -> tuple[np.ndarray, np.ndarray]:
    """The executed tool point (m, in W) once `frames` (counts, at their times) have played
    up to `t_end` (s) on the simulated servos, and the arm base's pose X_WB then (4x4)."""
    station = build_sim_diagram(params, scenario, camera=False)
    simulator, context = make_simulator(station, frames.q_planned[0])
    port = station.port(ports.SERVO_COUNTS)
    for k, t in enumerate(frames.t):
        if t > t_end:
            break
        port.FixValue(context, frames.counts[k])
        simulator.AdvanceTo(min(frames.t[k + 1] if k + 1 < len(frames.t) else t_end, t_end))
    X_WE = station.X_WE_true(context)
    p_ET = np.array([*params.tool.p_ET, 0.0])
    return X_WE[:3, :3] @ p_ET + X_WE[:3, 3], station.X_WB(context)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--robot", default="lekiwi", help="a packaged robot with bus servos (name)")
    ap.add_argument("--out", type=Path, help="JSON output path")
    args = ap.parse_args(argv)
    params = load_robot(args.robot)
    planner = VerifiedPlanner(params)
    unled = ServoQuantizer(params, dynamics=None)  # the same frames' counts, without the lead
    q_from = np.array([0.0, 2.0, -2.9, 0.9])
    rows, skipped = [], []
    for target in placements(params):
        # the servos with the play the host's model assumes (robot.toml servo.play_rad)
        scenario = Scenario(
            target=target, flaws=replace(Flaws.ideal(), servo_backlash_rad=params.servo.play_rad)
        )
        station = build_sim_diagram(params, scenario, camera=False)
        X_WB = station.X_WB(make_simulator(station)[1])
        X_BH = np.linalg.inv(X_WB) @ scenario.X_WH()
        try:
            vp = planner.plan(X_BH[:3, 3], X_BH[:3, 2], q_from)
        except PlanningError as e:  # said, not hidden: the JSON lists every placement left out
            skipped.append({"hole_B_m": [round(float(v), 3) for v in X_BH[:3, 3]], "why": str(e)})
            continue
        dwell = next(p for p in vp.plan.phases if p.name == "dwell")
        t_end = dwell.t_end
        kin = planner.quantizer.kin
        p_plan_B = kin.tool_point(vp.plan.evaluate(np.array([t_end]))[0])
        row = {"hole_B_m": [round(float(v), 3) for v in X_BH[:3, 3]]}
        for name, frames in (("led", vp.frames), ("unled", unled.frames(vp.plan, best_rounding=False))):
            p_W, X_WB_now = tip_at_dwell(params, scenario, frames, t_end)
            p_plan_W = X_WB_now[:3, :3] @ p_plan_B + X_WB_now[:3, 3]
            row[f"{name}_error_mm"] = float(np.linalg.norm(p_W - p_plan_W) * 1e3)
        rows.append(row)
    led = np.array([r["led_error_mm"] for r in rows])
    unled_e = np.array([r["unled_error_mm"] for r in rows])
    extra = {
        "placements": len(rows),
        "left_out": skipped,
        "led_max_mm": float(led.max()),
        "unled_min_mm": float(unled_e.min()),
        "unled_median_mm": float(np.median(unled_e)),
        "goal_mm": GOAL_M * 1e3,
        "led_within_goal": int((led <= GOAL_M * 1e3).sum()),
        "unled_within_goal": int((unled_e <= GOAL_M * 1e3).sum()),
        "stiffness_nm_per_rad": params.servo.stiffness_nm_per_rad,
    }
    report("droop", rows, extra, args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
