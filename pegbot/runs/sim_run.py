"""The mission in simulation: the simulated station, the judge of success beside it (from
the simulator's truth, never seen by the mission), and the run's report and files."""

from __future__ import annotations

import re
import time
from contextlib import contextmanager
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from pegbot.mission import Mission, MissionConfig, MissionResult
from pegbot.models import RobotParams
from pegbot.models.scenario import Scenario
from pegbot.planning.planner import VerifiedPlanner
from pegbot.robot_io.sim.judge import SimJudge
from pegbot.runlog import RunLog

DEPTH_TOL_M = 0.003  # the tip must reach the planned depth within this


@dataclass
class SimReport:
    """Outcome of a simulated mission (JSON-ready through `to_json`)."""

    success: bool
    reason: str | None
    phases: list[dict]
    hole_estimate_error_m: float | None
    insertion_error_m: float | None
    insertion_depth_m: float | None
    sim_time_s: float
    wall_time_s: float
    contacts: list[dict] = field(default_factory=list)
    wall_gap_m: float | None = None  # the peg's smallest gap to the hole's wall (m; None: never in)
    result: MissionResult | None = None
    serial: dict | None = None
    fault: dict | None = None

    @property
    def device_failed(self) -> bool:
        """A device error (serial link, board, camera) ended the run."""
        return self.fault is not None and self.fault.get("error") is not None

    def to_json(self) -> dict:
        data = {
            "success": self.success,
            "reason": self.reason,
            "phases": self.phases,
            "hole_estimate_error_m": self.hole_estimate_error_m,
            "insertion_error_m": self.insertion_error_m,
            "insertion_depth_m": self.insertion_depth_m,
            "sim_time_s": self.sim_time_s,
            "wall_time_s": self.wall_time_s,
            "contacts": self.contacts[:20],
            "wall_gap_m": self.wall_gap_m,
        }
        if self.serial is not None:
            data["serial"] = self.serial
        if self.fault is not None:
            data["fault"] = self.fault
        return data


@dataclass
class SimulatedRun:
    """What both simulated runs share, opened by `simulated_run`: the station's handle,
    the run log, the tap (or None), the judge beside the world, the planner, where the
    peg's tip was at the insertion's depth, and the wall clock's start (s)."""

    handle: object
    log: RunLog
    recorder: object
    judge: SimJudge
    planner: VerifiedPlanner
    scenario: Scenario
    t0: float
    depth_seen: dict = field(default_factory=dict)

    def start_view(self) -> None:
        """Record the Meshcat view from now (when the run has one)."""
        vis = self.handle.sim.world.visualizer
        if vis is not None:
            vis.StartRecording(set_transforms_while_recording=False)

    def stop_view(self) -> None:
        """Stop the view's recording and publish it."""
        vis = self.handle.sim.world.visualizer
        if vis is not None:
            vis.StopRecording()
            vis.PublishRecording()

    def judged(self, result, error: Exception | None = None, **extra) -> SimReport:
        """The run judged from the simulator's truth, logged, the log closed; a device
        `error` fails it whatever the world shows."""
        report = _judged(
            self.handle.sim,
            self.judge,
            result,
            self.depth_seen,
            self.planner,
            self.scenario,
            self.t0,
            **extra,
        )
        if error is not None:
            report.success, report.reason = False, f"device: {error}"
        self.log.write("judged", **{k: v for k, v in report.to_json().items() if k != "phases"})
        self.log.close()
        return report


@contextmanager
def simulated_run(
    params: RobotParams,
    scenario: Scenario,
    backend: str,
    *,
    log_path=None,
    planner: VerifiedPlanner | None = None,
    record=None,
    tap=None,
    sweep: bool = False,
    **options,
):
    """The skeleton of a run on the simulated robot, on the backend "sim" or "firmware"
    (`options` as open_station takes them): the station opened unstarted, the run's tap
    (`_tap`) and log, the scenario logged, the judge; the tap and the station closed
    whatever happens (a run that raised is recorded up to where it stopped, and its
    camera's world freed now rather than never: SimDiagram.release)."""
    from pegbot.stations import open_station

    t0 = time.perf_counter()
    handle = open_station(params, backend, scenario=scenario, start=None, **options)
    recorder = _tap(params, record, tap, sweep)
    try:
        log = RunLog(log_path)
        if recorder is not None:
            recorder.listen(log=log, **({} if handle.board is None else {"link": handle.board.link}))
        log.write("scenario", seed=scenario.seed, p_WH=scenario.p_WH(), axis_W=scenario.axis_W())
        yield SimulatedRun(
            handle, log, recorder, SimJudge(handle.sim), planner or VerifiedPlanner(params), scenario, t0
        )
    finally:
        if recorder is not None:
            recorder.close()
        handle.close()


def run_sim_mission(
    params: RobotParams,
    scenario: Scenario,
    *,
    log_path: Path | str | None = None,
    meshcat=None,
    planner: VerifiedPlanner | None = None,
    config: MissionConfig | None = None,
    record: Path | str | None = None,
    tap=None,
    sweep: bool = False,
) -> SimReport:
    """Run the whole mission on the simulated station (closed at the end) and judge it
    from the truth; `record`: the run's MCAP recording (pegbot.recording) goes there (as a
    sweep's episode records it, with `sweep`: `_tap`); `tap`: a RunTap whose sinks (a
    recorder, a viewer) see the run too."""
    taps = {"log_path": log_path, "planner": planner, "record": record, "tap": tap, "sweep": sweep}
    with simulated_run(params, scenario, "sim", meshcat=meshcat, **taps) as run:
        station = run.handle.station
        if run.recorder is not None:
            station = run.recorder.attach(station)

        def at_depth(vp):
            run.depth_seen["tip_H"] = run.judge.tool_tip_in_H()

        run.start_view()
        mission = Mission(station, params, run.log, config, run.planner, on_insert_depth=at_depth)
        if run.recorder is not None:
            run.recorder.listen(mission=mission)
        run.judge.watch_contacts()  # any contact between the arm and the world is a collision
        result = mission.run()
        run.stop_view()
        return run.judged(result)


def _tap(params: RobotParams, record: Path | str | None, tap, sweep: bool = False):
    """The run's tap: `tap`'s sinks, and a recorder to `record` when given (None: neither).
    For a `sweep`, where every core already runs an episode, the recorder works in the
    run's own thread (a thread of its own costs more there than it saves) and holds a
    frame's depth only where the mission read it."""
    if record is None:
        return tap or None
    from pegbot.recording.tap import RunRecorder, RunTap

    sinks = [RunRecorder(record, params)] + ([] if tap is None else [s.sink for s in tap.sinks])
    return RunTap(params, sinks, threaded=not sweep, every_depth=not sweep)


def _geometry_kind(name: str) -> str:
    """A collision geometry's name without its model, index and suffix: "board::wall_07_collision"
    is "wall"."""
    return re.sub(r"(_\d+)?(_collision)?$", "", name.split("::")[-1])


def _judged(station, judge, result, depth_seen, planner, scenario, t0, **extra) -> SimReport:
    """The report of a run from the simulator's truth: the hole estimate, the peg's depth and
    lateral error at the planned depth, contacts."""
    hole_err = None
    if result is not None and result.hole_B is not None:
        X_WB = station.world.X_WB(station.context)
        p_W = (X_WB @ np.append(result.hole_B, 1.0))[:3]
        hole_err = float(np.linalg.norm(p_W - scenario.p_WH()))
    ins_err = ins_depth = None
    success, reason = (result.success, result.reason) if result is not None else (False, None)
    if "tip_H" in depth_seen:
        tip = depth_seen["tip_H"]
        ins_err, ins_depth = float(np.hypot(tip[0], tip[1])), float(tip[2])
    if success:
        clearance = planner.clearance_m
        planned_depth = result.plan.plan.depth_m
        if ins_depth is None or ins_depth < planned_depth - DEPTH_TOL_M:
            reached = 1000 * (ins_depth or 0.0)
            success, reason = (
                False,
                f"peg stopped at {reached:.1f} mm of the planned {1000 * planned_depth:.0f} mm",
            )
        elif ins_err > clearance:
            success, reason = (
                False,
                f"lateral error {1000 * ins_err:.2f} mm beyond the {1000 * clearance:.1f} mm clearance",
            )
        elif judge.contacts:
            c = judge.contacts[0]
            where = " / ".join(_geometry_kind(g) for g in c["geometries"])
            success, reason = False, f"collision: {' / '.join(c['bodies'])} ({where}) at t = {c['t']:.2f} s"
    return SimReport(
        success=success,
        reason=reason,
        phases=result.phases if result is not None else [],
        hole_estimate_error_m=hole_err,
        insertion_error_m=ins_err,
        insertion_depth_m=ins_depth,
        sim_time_s=station.time(),
        wall_time_s=time.perf_counter() - t0,
        contacts=list(judge.contacts),
        wall_gap_m=judge.wall_gap_m,
        result=result,
        **extra,
    )


POST_FAULT_S = 1.0  # after a device error the world runs on this long, the host silent (s)
MOVING_M_S = 0.01  # the car moves while faster than this (m/s)
LISTEN_WINDOW_S = 0.05  # the car's speed just before the fault comes from samples this far back (s)


def _fault_report(loop, error: Exception | None) -> dict | None:
    """The report's `fault`: what was injected, the device error it caused (if any) and, after
    one, how the robot behaved (`_after_fault`); None for a run with neither."""
    if not loop.injected and error is None:
        return None
    device = [f for f in loop.injected if f["kind"] != "noise"]
    t_fault = device[0]["t_s"] if device else loop.now()
    fault = {"injected": loop.injected, "error": None if error is None else str(error)}
    if error is not None:
        fault["error_kind"] = type(error).__name__
        fault["detected_t_s"] = loop.now()
        fault.update(_after_fault(loop, t_fault))
    return fault


def _after_fault(loop, t_fault: float) -> dict:
    """How the robot behaved after a fault at `t_fault` (s): when the board's motor drive
    went off for good and when the car stopped (s after the fault), how far the arm moved
    (rad) while the host was silent, POST_FAULT_S on, and how far in its second half (it
    holds: nothing)."""
    sim = loop.sim
    loop.sync()
    q_before = sim.world.true_arm_q(sim.context).copy()
    t_silent = loop.now()
    loop.advance(0.5 * POST_FAULT_S)
    loop.sync()
    q_mid = sim.world.true_arm_q(sim.context).copy()
    loop.advance(0.5 * POST_FAULT_S)
    loop.sync()
    q_after = sim.world.true_arm_q(sim.context)
    before = [d for t, d in loop.drive if t <= t_fault]
    off_from = t_fault if not (before and any(before[-1])) else None  # None: the drive is on
    for t, duties in loop.drive:
        if t > t_fault:
            off_from = None if any(duties) else (t if off_from is None else off_from)
    car = [c for c in loop.car if c[0] >= t_fault - LISTEN_WINDOW_S]
    moving = [
        t1
        for (t0, x0), (t1, x1) in zip(car, car[1:], strict=False)
        if t1 > t0 and abs(x1 - x0) / (t1 - t0) > MOVING_M_S
    ]
    return {
        "motors_off_after_s": None if off_from is None else off_from - t_fault,
        "car_stopped_after_s": max(0.0, (moving[-1] if moving else t_fault) - t_fault),
        "arm_moved_rad": float(np.max(np.abs(q_after - q_before))),
        "arm_drift_rad": float(np.max(np.abs(q_after - q_mid))),
        "host_silent_from_s": t_silent,
    }


def run_firmware_mission(
    params: RobotParams,
    scenario: Scenario,
    *,
    faults=(),
    log_path: Path | str | None = None,
    serial_log: Path | str | None = None,
    meshcat=None,
    planner: VerifiedPlanner | None = None,
    config: MissionConfig | None = None,
    boot_delay_s: float | None = None,
    timeout_s: float = 0.1,
    record: Path | str | None = None,
    tap=None,
    sweep: bool = False,
) -> SimReport:
    """The mission through the real robot's host code (`robot_run`: serial link, driver,
    hardware station) and the real firmware under simavr, on the simulated robot, all on the
    simulation's clock; `faults` (robot_io.firmware_loop.loop.Fault) injected on the way. A device
    error ends the run as on the robot (the car stopped if the board still answers); the
    world then runs on POST_FAULT_S with the host silent, and the report's `fault` says how
    the robot behaved. `record`: the run's MCAP recording (with the serial lines) goes there."""
    from pegbot.robot_io.exceptions import RobotIOError
    from pegbot.robot_io.firmware_loop.loop import STOCK_BOOT_DELAY_S
    from pegbot.runs.robot_run import run_mission, stop_after_fault

    boot = STOCK_BOOT_DELAY_S if boot_delay_s is None else boot_delay_s
    taps = {"log_path": log_path, "planner": planner, "record": record, "tap": tap, "sweep": sweep}
    wire = {"faults": faults, "boot_delay_s": boot, "timeout_s": timeout_s, "serial_log": serial_log}
    with simulated_run(params, scenario, "firmware", meshcat=meshcat, **wire, **taps) as run:
        loop, link = run.handle.loop, run.handle.board.link
        run.log.write("firmware", faults=[str(f) for f in faults], boot_delay_s=boot)
        station = result = error = None
        run.judge.watch_contacts()  # its contacts and the peg read after the loop has synced the plant
        run.start_view()
        try:
            station = run.handle.start(wrap=None if run.recorder is None else run.recorder.attach)

            def at_depth(vp):
                loop.sync()
                run.depth_seen["tip_H"] = run.judge.tool_tip_in_H()

            result = run_mission(
                station,
                params,
                run.log,
                config,
                planner=run.planner,
                on_insert_depth=at_depth,
                observer=run.recorder,
            )
        except RobotIOError as e:
            error = e
            stop_after_fault(station, run.log, e, t=loop.now())
        fault = _fault_report(loop, error)
        loop.sync()
        run.stop_view()
        return run.judged(result, error, serial=dict(link.stats), fault=fault)


def write_run_files(
    report: SimReport, out_dir: Path, params: RobotParams, meshcat=None, planner=None
) -> list[str]:
    """camera.png (the measuring frame, detection drawn), plan.png and preview.html when
    there is something to write; returns the names written."""
    import cv2

    from pegbot.perception.annotate import annotate
    from pegbot.planning.plan_io import plot_plan

    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    m = report.result.sighting if report.result else None
    if m is not None:
        cv2.imwrite(str(out_dir / "camera.png"), annotate(m.frame.color, m.detection))
        written.append("camera.png")
    vp = report.result.plan if report.result else None
    if vp is not None and planner is not None:
        plot_plan(planner.to_json(vp), out_dir / "plan.png", params.joint_names)
        written.append("plan.png")
    if meshcat is not None:
        (out_dir / "preview.html").write_text(meshcat.StaticHtml())
        written.append("preview.html")
    return written
