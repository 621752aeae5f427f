"""The mission on a robot behind the hardware station, shared by `pegbot run` (the real
Uno and camera) and `pegbot sim --firmware` (the emulated Uno and the simulated robot): the
handshake, park -> home, the mission, home -> park; and what to do when a device fails."""

from __future__ import annotations

from pegbot.arm_motion import move_arm
from pegbot.mission import Mission, MissionConfig, MissionResult
from pegbot.models import RobotParams
from pegbot.robot_io.exceptions import RobotIOError
from pegbot.robot_io.hardware.station import park_pose
from pegbot.runlog import RunLog


def run_mission(
    station, params: RobotParams, log: RunLog, config: MissionConfig | None = None, **mission_kw
) -> MissionResult:
    """The mission, then the car stopped and the arm back at its park pose."""
    result = Mission(station, params, log, config, **mission_kw).run()
    station.command_base(0.0)
    move_arm(station, params, park_pose(params))
    log.write("parked", q=park_pose(params))
    return result


def stop_after_fault(station, log: RunLog, error: Exception, t: float | None = None) -> bool:
    """After a device error: log it, then stop the car at once if the board still answers
    (the servos hold their last pulses). Returns whether the stop got through; when it does
    not, the firmware's 300 ms watchdog stops the car."""
    log.write("device_error", kind=type(error).__name__, message=str(error), t=t)
    if station is None:
        return False
    try:
        station.halt()
    except RobotIOError as e:
        log.write("stop_failed", message=str(e))
        return False
    log.write("stopped")
    return True
