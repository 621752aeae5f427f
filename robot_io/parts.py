"""The parts' kinds: what each kind of actuator, base and camera supplies, registered by name.

A robot.toml names the kind of each of its parts (`[parts]`, `pegbot.models.params.Parts`);
the station backends (`pegbot.stations`) build a robot from its parts' kinds, never from the
kinds' names. A kind supplies, as "module:attribute" references or callables:

- `simulated`: adds the part to the simulated world (`pegbot.robot_io.sim.world.SimBuild`)
  and returns its handle there (see `robot_io/sim/parts.py` for the packaged kinds');
- `board`: the link and the board it is driven over (parts on one board share it); the
  board's `driver` opens it on a port, its `emulator` puts the real driver in the loop;
- `driver`: the part's hardware driver (a camera's frame source, resolved by the station
  opener, which may import every package);
- `calibration`: the `pegbot calibrate` steps that measure it;
- `tables`: the robot.toml tables that hold its figures (its schema).

A new kind is a module and a `register_part(...)` call (or a `pegbot.parts` entry point
naming a module that makes the call), never an edit to the station's code.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from importlib.metadata import entry_points

from pegbot.robot_io.exceptions import UnknownPartError

ROLES = ("actuators", "base", "camera")
ENTRY_POINT_GROUP = "pegbot.parts"


@dataclass(frozen=True)
class BoardKind:
    """A board the parts are driven through: `driver(params, port, timeout_s, log)` opens
    the host's driver on a port; `emulator` the in-the-loop board for the simulated robot."""

    name: str
    summary: str
    driver: str | Callable
    emulator: str | Callable | None = None


@dataclass(frozen=True)
class PartKind:
    """One kind of part. `units` names an actuator's own command units (what its station
    echoes beside the angles in rad)."""

    name: str
    role: str
    summary: str
    tables: tuple[str, ...] = ()
    simulated: str | Callable | None = None
    board: str | None = None
    driver: str | Callable | None = None
    calibration: tuple[str, ...] = ()
    units: str = ""
    extra: dict = field(default_factory=dict)

    def __post_init__(self):
        if self.role not in ROLES:
            raise ValueError(f"part kind {self.name!r}: role {self.role!r} is not one of {', '.join(ROLES)}")

    def supplies(self) -> list[str]:
        """What the kind supplies, by name: 'simulated', 'driver', 'emulator', 'calibration'."""
        board = _BOARDS.get(self.board) if self.board else None
        have = {
            "simulated": self.simulated is not None,
            "driver": self.driver is not None or board is not None,
            "emulator": board is not None and board.emulator is not None,
            "calibration": bool(self.calibration),
        }
        return [k for k, v in have.items() if v]


_KINDS: dict[str, PartKind] = {}
_BOARDS: dict[str, BoardKind] = {}
_loaded = False


def register_part(kind: PartKind, *, replace: bool = False) -> PartKind:
    """Make `kind` known by its name (a second kind of the same name: ValueError, unless
    `replace`). Returns it."""
    if kind.name in _KINDS and not replace and _KINDS[kind.name] != kind:
        raise ValueError(f"a part kind named {kind.name!r} is registered already")
    _KINDS[kind.name] = kind
    return kind


def unregister_part(name: str) -> None:
    """Forget the kind `name` (a test's toy kind)."""
    _KINDS.pop(name, None)


def register_board(board: BoardKind, *, replace: bool = False) -> BoardKind:
    """Make the board kind `board` known by its name."""
    if board.name in _BOARDS and not replace and _BOARDS[board.name] != board:
        raise ValueError(f"a board named {board.name!r} is registered already")
    _BOARDS[board.name] = board
    return board


def _load() -> None:
    """The packaged kinds, then those of installed plug-ins (`pegbot.parts` entry points)."""
    global _loaded
    if _loaded:
        return
    _loaded = True
    importlib.import_module("pegbot.robot_io.part_kinds")
    for ep in entry_points(group=ENTRY_POINT_GROUP):
        ep.load()


def part_kinds(role: str | None = None) -> list[PartKind]:
    """Every registered kind (of `role`), by name."""
    _load()
    return sorted((k for k in _KINDS.values() if role in (None, k.role)), key=lambda k: k.name)


def part_kind(name: str, role: str | None = None) -> PartKind:
    """The kind `name` (of `role`, when given); UnknownPartError lists the known ones."""
    _load()
    kind = _KINDS.get(name)
    if kind is None or (role is not None and kind.role != role):
        raise UnknownPartError(name, role, [k.name for k in part_kinds(role)])
    return kind


def board_kind(name: str) -> BoardKind:
    """The board kind `name`."""
    _load()
    if name not in _BOARDS:
        raise UnknownPartError(name, "board", sorted(_BOARDS))
    return _BOARDS[name]


def robot_parts(params) -> dict[str, PartKind]:
    """The kinds of `params`' parts by role, each checked to be known and of its role."""
    return {role: part_kind(name, role) for role, name in params.parts.items()}


def resolve(ref: str | Callable) -> Callable:
    """A "module:attribute" reference's object (a callable is its own)."""
    if callable(ref):
        return ref
    module, _, attr = ref.partition(":")
    return getattr(importlib.import_module(module), attr)
