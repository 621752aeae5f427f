"""The one place a station is opened, for every command, example and benchmark.

`open_station(params, backend, ...)` builds the robot `params` describes from its parts'
kinds (`pegbot.robot_io.parts`) on a backend: "sim" (the simulated robot), "hardware" (the
real one, its board on a serial port) or "firmware" (the robot's own code path against its
board's emulator driving the simulated robot). Backends are registered by name
(`@backend("name")`); a backend never branches on a part's kind, only asks the kind what it
supplies. A backend is a function (handle, options) that fills the handle.

The handle is a context manager: `with open_station(params, "sim") as station:` gives the
started station and closes it on success, error or interrupt (halting it first when the
block raised). Starts: "home" greets the board, holds the park pose and goes home at the
speed limits; "park" greets it and holds the park pose; "last" holds the pose pegbot last
left the arm in on that port (`pegbot.arm_state`; the park pose without a record); None
leaves the start to the caller. `close()` records the real robot's last commanded pose and
releases what was opened, last opened first. Units: s, rad.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from pegbot.arm_motion import move_arm
from pegbot.arm_state import last_pose, record_pose
from pegbot.exceptions import UsageError
from pegbot.models import RobotParams
from pegbot.models.scenario import Scenario
from pegbot.robot_io.hardware.station import HardwareStation, park_pose
from pegbot.robot_io.parts import board_kind, resolve, robot_parts

STARTS = ("home", "park", "last", None)
_BACKENDS: dict[str, Callable] = {}


def backend(name: str):
    """Register the decorated function (handle, options) as the backend `name`."""

    def register(fn):
        _BACKENDS[name] = fn
        return fn

    return register


@dataclass(frozen=True)
class StationOptions:
    """What a backend may use: the simulated world (`scenario`, the ChArUco board `charuco`
    in the target's place, `meshcat` to draw in, the arm's start `q0`), the board's `port`
    and reply `timeout_s` (s), `serial_log` (every line written there), the hardware
    `camera` source, and for the firmware in the loop the `faults` injected and the
    bootloader's `boot_delay_s` (s)."""

    scenario: Scenario | None = None
    charuco: object = None
    meshcat: object = None
    port: str | None = None
    timeout_s: float = 0.1
    serial_log: Path | str | None = None
    camera: object = None
    faults: tuple = ()
    boot_delay_s: float | None = None
    q0: object = None  # the simulated arm's start (rad; default: home, the park pose under "firmware")


@dataclass
class StationHandle:
    """An opened station and what it was built of. `station` is the Station the mission
    drives (None until started, except on "sim"); `sim` the simulated robot (for a judge
    watching the simulator's truth; None on the robot); `board` the board's driver;
    `loop` its emulator in the loop; `camera` the frame source a hardware station reads."""

    backend: str
    params: RobotParams
    station: object | None = None
    sim: object | None = None
    loop: object | None = None
    board: object | None = None
    camera: object | None = None
    port: str | None = None
    station_cls: type = HardwareStation
    station_kw: dict = field(default_factory=dict)
    _closers: list = field(default_factory=list)

    def start(self, pose: str = "home", live=None, wrap=None):
        """Greet the board and hold the park pose (or, with "last", where pegbot left the arm
        on this port), then with "home" go home at the speed limits; drawn in the LiveArmView
        `live`, if given, and passed through `wrap(station)` (a recorder's), if given.
        Returns the station."""
        if self.backend == "sim":
            return self.station
        if pose not in ("home", "park", "last"):
            raise ValueError(f"start pose {pose!r}: 'home', 'park' or 'last'")
        q0 = park_pose(self.params)
        if pose == "last" and self.port is not None:
            recorded = last_pose(self.port, self.params)
            q0 = q0 if recorded is None else recorded
        self.board.handshake()
        station = self.station_cls(self.board, self.params, self.camera, q0=q0, **self.station_kw)
        if live is not None:
            from pegbot.preview import LiveStation

            station = LiveStation(station, live)
        self.station = station if wrap is None else wrap(station)
        if pose == "home":
            move_arm(self.station, self.params, self.params.home_q)
        return self.station

    def halt(self) -> None:
        """Stop the base and hold the arm, when the station was started."""
        if self.station is not None:
            self.station.halt()

    def close(self) -> None:
        """Record where the real robot's arm was left, then release the link, the emulated
        board and the simulated world, last opened first."""
        if self.backend == "hardware" and self.station is not None and self.port is not None:
            record_pose(self.port, self.params, self.station.command_echo().q)
        while self._closers:
            self._closers.pop()()

    def __enter__(self):
        return self.station

    def __exit__(self, kind, error, tb) -> None:
        try:
            if error is not None:
                try:
                    self.halt()
                except Exception:  # noqa: BLE001 - the board may be what failed; close anyway
                    pass
        finally:
            self.close()


def open_station(
    params: RobotParams, backend_name: str = "sim", *, start: str | None = "home", live=None, **options
) -> StationHandle:
    """Open `params`' robot on the backend `backend_name` (one registered with `@backend`), with `options` as
    StationOptions names them, and start it (`start`, see the module). A start that fails
    closes what was opened and raises."""
    opener = _BACKENDS.get(backend_name)
    if opener is None:
        raise ValueError(f"station backend {backend_name!r}: one of {', '.join(_BACKENDS)}")
    if start not in STARTS:
        raise ValueError(f"start {start!r}: 'home', 'park', 'last' or None")
    handle = StationHandle(backend_name, params)
    try:
        opener(handle, StationOptions(**options))
        if start is not None:
            handle.start(start, live)
    except BaseException:
        handle.close()
        raise
    return handle


def require_parts(params: RobotParams, need: str) -> None:
    """UsageError unless every part's kind supplies `need`: "simulated" (its simulated
    model) or "driver" (its board's or its own driver, the real robot's)."""
    for role, kind in robot_parts(params).items():
        have = kind.simulated is not None if need == "simulated" else "driver" in kind.supplies()
        if not have:
            what = "simulated model" if need == "simulated" else "driver for the real robot"
            raise UsageError(
                f"{params.name}: its {_whose(role)} kind {kind.name} has no {what} yet "
                "(`pegbot robots` lists what each kind supplies)"
            )


def _whose(role: str) -> str:
    """A role's possessive: the actuators', the camera's."""
    return role + ("'" if role.endswith("s") else "'s")


# which parts' kinds a `pegbot calibrate` step measures (PartKind.calibration names it)
CALIBRATION_ROLES = {"servo": ("actuators",), "camera": ("camera",), "arm": ("actuators", "camera")}


def require_calibration(params: RobotParams, step: str) -> None:
    """UsageError unless the kinds of the parts `pegbot calibrate STEP` measures supply it."""
    kinds = robot_parts(params)
    for role in CALIBRATION_ROLES[step]:
        kind = kinds[role]
        if step not in kind.calibration:
            raise UsageError(
                f"{params.name}: its {_whose(role)} kind {kind.name} has no `pegbot calibrate {step}` yet "
                "(`pegbot robots` lists what each kind supplies)"
            )


def _board_of(params: RobotParams):
    """The board kind that drives `params`' actuators and base (one board for both)."""
    kinds = robot_parts(params)
    name = kinds["actuators"].board
    require_parts(params, "driver")
    if name is None or kinds["base"].board != name:
        raise UsageError(
            f"{params.name}: its actuators ({kinds['actuators'].name}) and base ({kinds['base'].name}) "
            "are not on one board; a station drives both through one"
        )
    return board_kind(name)


def _simulated(handle: StationHandle, o: StationOptions, q0=None):
    from pegbot.robot_io.sim.simulated import SimulatedStation

    require_parts(handle.params, "simulated")

    handle.sim = SimulatedStation(
        handle.params, o.scenario or Scenario(), meshcat=o.meshcat, charuco=o.charuco, q0=q0
    )
    handle._closers.append(handle.sim.close)
    return handle.sim


@backend("sim")
def _open_sim(handle: StationHandle, o: StationOptions) -> None:
    """The simulated robot, at `o.q0` (default: home)."""
    handle.station = _simulated(handle, o, o.q0)


@backend("hardware")
def _open_hardware(handle: StationHandle, o: StationOptions) -> None:
    """The real robot: its board's driver on `o.port`, `o.camera` its camera."""
    if o.port is None:
        raise UsageError("--port is needed for the robot (or --sim for the simulated one)")
    board = _board_of(handle.params)
    handle.port, handle.camera = o.port, o.camera
    try:
        handle.board = resolve(board.driver)(handle.params, o.port, o.timeout_s, o.serial_log)
    except OSError as e:
        raise UsageError(f"cannot write the serial log {o.serial_log}: {e.strerror or e}") from None
    handle._closers.append(handle.board.close)


@backend("firmware")
def _open_firmware(handle: StationHandle, o: StationOptions) -> None:
    """The simulated robot at its park pose, driven by the host's own driver through its
    board's emulator (faults injected on the wire), the simulated camera read through it."""
    board = _board_of(handle.params)
    if board.emulator is None:
        raise UsageError(f"the board {board.name} has no emulator: --firmware needs one")
    sim = _simulated(handle, o, q0=park_pose(handle.params))
    seed = (o.scenario or Scenario()).seed
    try:
        emulated = resolve(board.emulator)(
            sim, handle.params, o.faults, o.boot_delay_s, seed, o.timeout_s, o.serial_log
        )
    except OSError as e:
        raise UsageError(f"cannot write the serial log {o.serial_log}: {e.strerror or e}") from None
    handle._closers.append(emulated.close)
    handle.loop, handle.board, handle.camera = emulated.loop, emulated.driver, emulated.loop.camera
    handle.station_cls, handle.station_kw = emulated.station_cls, {"loop": emulated.loop}
