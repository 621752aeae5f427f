"""The one place a station is opened, for every command: the simulated robot (`sim`), the
real one on a serial port (`hardware`), or the robot's own code path against pegbot-fw
under simavr driving the simulated robot (`firmware`, the firmware in the loop).

`open_station(kind, params, ...)` builds it and, unless `start=None`, starts it: "home"
greets the board, holds the park pose and goes home at the speed limits; "park" greets
the board and holds the park pose; "last" greets it and holds the pose pegbot last left
the arm in on that port (`pegbot.arm_state`; the park pose without a record). The handle's
`close()` records the real robot's last commanded pose and releases what it opened (the
serial link, the emulated board, the simulated world); stopping or parking the robot
first is the caller's choice. Units: s, rad.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from pegbot.arm_state import last_pose, record_pose
from pegbot.exceptions import UsageError
from pegbot.mission.robot_run import start_robot
from pegbot.models import RobotParams
from pegbot.models.scenario import Scenario
from pegbot.robot_io.hardware.drivers import Uno
from pegbot.robot_io.hardware.serial_link import SerialLink
from pegbot.robot_io.hardware.station import HardwareStation, park_pose

KINDS = ("sim", "hardware", "firmware")
STARTS = ("home", "park", "last", None)


@dataclass
class StationHandle:
    """An opened station and what it was built from: `sim` (the simulated robot, for the
    `sim` and `firmware` kinds), `loop` (the firmware loop), `uno` (the board's driver),
    `camera` (the camera source the hardware station reads). `station` is None until
    started (except for `sim`, which needs no start)."""

    kind: str
    params: RobotParams
    station: object | None = None
    sim: object | None = None
    loop: object | None = None
    uno: Uno | None = None
    camera: object | None = None
    port: str | None = None
    _closers: list = field(default_factory=list)

    def start(self, pose: str = "home", live=None, wrap=None):
        """Greet the board and hold the park pose, then (`pose="home"`) go home at the speed
        limits; drawn in the LiveArmView `live`, if given, and passed through `wrap(station)`
        (a recorder's), if given. Returns the station."""
        if self.kind == "sim":
            return self.station
        if pose not in ("home", "park", "last"):
            raise ValueError(f"start pose {pose!r}: 'home', 'park' or 'last'")
        cls, extra = HardwareStation, {}
        if self.kind == "firmware":
            from pegbot.robot_io.firmware_loop.loop import FirmwareStation

            cls, extra = FirmwareStation, {"loop": self.loop}
        if pose == "home":
            self.station = start_robot(self.uno, self.params, self.camera, cls, live=live, wrap=wrap, **extra)
        else:
            q0 = park_pose(self.params)
            if pose == "last" and self.kind == "hardware":
                recorded = last_pose(self.port, self.params)
                q0 = q0 if recorded is None else recorded
            self.uno.handshake()
            self.station = cls(self.uno, self.params, self.camera, q0=q0, **extra)
            if wrap is not None:
                self.station = wrap(self.station)
        return self.station

    def close(self) -> None:
        """Record where the real robot's arm was left, then release the link, the emulated
        board and the simulated world, last opened first."""
        if self.kind == "hardware" and self.station is not None and self.uno.last_frame is not None:
            record_pose(self.port, self.params, self.station.servo_echo())
        while self._closers:
            self._closers.pop()()


def open_uno(params: RobotParams, port: str, timeout_s: float, serial_log: Path | str | None = None) -> Uno:
    """The Uno's driver on `port` (`timeout_s` a reply's wait, s; every line to `serial_log`)."""
    try:
        link = SerialLink(port, timeout_s=timeout_s, log_path=serial_log)
    except OSError as e:
        raise UsageError(f"cannot write the serial log {serial_log}: {e.strerror or e}") from None
    return Uno(link, params)


def firmware_loop(sim, params: RobotParams, faults=(), boot_delay_s: float | None = None, seed: int = 0):
    """The emulated Uno (pegbot-fw under simavr, built for `params`) in lockstep with the
    simulated station `sim`, `faults` injected on its wire; `boot_delay_s` its bootloader's
    wait (s, default the stock one)."""
    from pegbot.robot_io.firmware_loop.loop import STOCK_BOOT_DELAY_S, EmulatedBoard, FirmwareLoop

    boot = STOCK_BOOT_DELAY_S if boot_delay_s is None else boot_delay_s
    return FirmwareLoop(sim, EmulatedBoard(params=params, boot_delay_s=boot), faults, seed=seed)


def firmware_link(loop, timeout_s: float = 0.1, serial_log: Path | str | None = None) -> SerialLink:
    """The host's serial link to the loop's emulated Uno, on the loop's clock (`timeout_s` a
    reply's wait, s; every line written to `serial_log`, if given)."""
    try:
        return SerialLink(
            "emulated-uno", timeout_s=timeout_s, log_path=serial_log, clock=loop, opener=loop.open_port
        )
    except OSError as e:
        raise UsageError(f"cannot write the serial log {serial_log}: {e.strerror or e}") from None


def open_station(
    kind: str,
    params: RobotParams,
    *,
    start: str | None = "home",
    scenario: Scenario | None = None,
    charuco=None,
    meshcat=None,
    port: str | None = None,
    timeout_s: float = 0.1,
    serial_log: Path | str | None = None,
    camera=None,
    live=None,
    faults=(),
    boot_delay_s: float | None = None,
) -> StationHandle:
    """Open a station of `kind` ("sim", "hardware", "firmware"). `sim` and `firmware` build
    the simulated robot of `scenario` (the ChArUco board `charuco` in the target's place;
    drawn in `meshcat`); `hardware` talks to the board on `port` and reads `camera`;
    `firmware` runs pegbot-fw under simavr with `faults` injected and the simulated D435i as
    its camera. A start that fails closes what was opened and raises."""
    if kind not in KINDS:
        raise ValueError(f"station kind {kind!r}: one of {', '.join(KINDS)}")
    if start not in STARTS:
        raise ValueError(f"start {start!r}: 'home', 'park', 'last' or None")
    handle = StationHandle(kind, params, camera=camera)
    if kind == "hardware":
        if port is None:
            raise UsageError("--port is needed for the robot (or --sim for the simulated one)")
        handle.port = port
        handle.uno = open_uno(params, port, timeout_s, serial_log)
        handle._closers.append(handle.uno.link.close)
    else:
        from pegbot.robot_io.sim.station import SimulatedStation

        scenario = scenario or Scenario()
        q0 = park_pose(params) if kind == "firmware" else None
        handle.sim = SimulatedStation(params, scenario, meshcat=meshcat, charuco=charuco, q0=q0)
        handle._closers.append(handle.sim.close)
        if kind == "sim":
            handle.station = handle.sim
            return handle
        handle.loop = firmware_loop(handle.sim, params, faults, boot_delay_s, scenario.seed)
        handle._closers.append(handle.loop.close)
        try:
            link = firmware_link(handle.loop, timeout_s, serial_log)
        except UsageError:
            handle.close()
            raise
        handle._closers.append(link.close)
        handle.uno, handle.camera = Uno(link, params), handle.loop.camera
    if start is not None:
        try:
            handle.start(start, live)
        except BaseException:
            handle.close()
            raise
    return handle
