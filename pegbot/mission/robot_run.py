"""The mission on a robot behind the hardware station, shared by `pegbot run` (the real
Uno and camera) and `pegbot sim --firmware` (the emulated Uno and the simulated robot): the
handshake, park -> home, the mission, home -> park; and what to do when a device fails."""

from __future__ import annotations

from pegbot.arm_motion import move_arm
from pegbot.mission import Mission, MissionConfig, MissionResult
from pegbot.mission.runlog import RunLog
from pegbot.models import RobotParams
from pegbot.robot_io.exceptions import RobotIOError
from pegbot.robot_io.hardware.station import HardwareStation, park_pose


def start_robot(
    uno, params: RobotParams, camera, station_cls=HardwareStation, live=None, wrap=None, **station_kw
):
    """Greet the board (waiting out its boot), then hold the park pose (its outputs are off
    after the reset; the first frame is where the arm was left) and go home from there at
    the speed limits. Returns the station (drawn in the LiveArmView `live`, if given; then
    passed through `wrap(station)`, e.g. a recorder's, if given)."""
    uno.handshake()
    station = station_cls(uno, params, camera, q0=park_pose(params), **station_kw)
    if live is not None:
        from pegbot.preview import LiveStation

        station = LiveStation(station, live)
    if wrap is not None:
        station = wrap(station)
    move_arm(station, params, params.home_q)
    return station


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
