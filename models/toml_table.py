"""Strict, typed reading of TOML tables: every key checked, every error names key and file."""

from __future__ import annotations

import dataclasses
import math
import tomllib
import typing
from pathlib import Path
from typing import Any

import numpy as np

from pegbot.models.exceptions import ModelFileError, ParameterError


def read_toml(path: Path | str) -> dict[str, Any]:
    """Parse a TOML file; unreadable or malformed files raise `ModelFileError`."""
    from pegbot.models.input_files import read_input_text

    path = Path(path)
    text = read_input_text(path)
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ModelFileError(path, f"not valid TOML: {e}") from None
    except RecursionError:
        raise ModelFileError(path, "not valid TOML: nested too deep") from None


class Table:
    """A view of one TOML table that records which keys were read.

    Call `finish()` once every expected key has been read: keys left over are
    reported as unknown (typos never pass silently).
    """

    _MISSING = object()

    def __init__(self, data: dict[str, Any], file: Path | str, prefix: str = ""):
        self.data = data
        self.file = Path(file)
        self.prefix = prefix
        self._used: set[str] = set()

    def key(self, name: str) -> str:
        """Dotted name of `name` inside this table."""
        return f"{self.prefix}.{name}" if self.prefix else name

    def error(self, name: str, reason: str) -> ParameterError:
        return ParameterError(self.file, self.key(name), reason)

    def has(self, name: str) -> bool:
        return name in self.data

    def _get(self, name: str, default: Any) -> Any:
        self._used.add(name)
        if name in self.data:
            return self.data[name]
        if default is self._MISSING:
            raise self.error(name, "missing; add it to the file")
        return default

    def table(self, name: str, default: dict | None = None) -> Table:
        value = self._get(name, self._MISSING if default is None else default)
        if not isinstance(value, dict):
            raise self.error(name, f"must be a table, got {value!r}")
        return Table(value, self.file, self.key(name))

    def tables(self, name: str) -> dict[str, Table]:
        """Sub-tables of table `name`, by their names."""
        outer = self.table(name)
        result = {k: outer.table(k) for k in list(outer.data)}
        outer.finish()
        return result

    def float(self, name: str, default: Any = _MISSING, *, positive: bool = False) -> float:
        value = self._get(name, default)
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise self.error(name, f"must be a number, got {value!r}")
        value = float(value)
        if not math.isfinite(value):
            raise self.error(name, f"must be finite, got {value!r}")
        if positive and value <= 0.0:
            raise self.error(name, f"must be > 0, got {value!r}")
        return value

    def int(self, name: str, default: Any = _MISSING, *, choices: tuple[int, ...] = ()) -> int:
        value = self._get(name, default)
        if isinstance(value, bool) or not isinstance(value, int):
            raise self.error(name, f"must be an integer, got {value!r}")
        if choices and value not in choices:
            raise self.error(name, f"must be one of {list(choices)}, got {value!r}")
        return value

    def str(self, name: str, default: Any = _MISSING) -> str:
        value = self._get(name, default)
        if not isinstance(value, str):
            raise self.error(name, f"must be a string, got {value!r}")
        return value

    def floats(self, name: str, n: int | None = None, default: Any = _MISSING) -> tuple[float, ...]:
        value = self._get(name, default)
        if not isinstance(value, (list, tuple)) or (n is not None and len(value) != n):
            want = f"a list of {n} numbers" if n is not None else "a list of numbers"
            raise self.error(name, f"must be {want}, got {value!r}")
        out = []
        for v in value:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise self.error(name, f"must hold finite numbers only, got {value!r}")
            out.append(float(v))
        return tuple(out)

    def strs(self, name: str, n: int | None = None) -> tuple[str, ...]:
        value = self._get(name, self._MISSING)
        if (
            not isinstance(value, list)
            or (n is not None and len(value) != n)
            or not all(isinstance(v, str) for v in value)
        ):
            raise self.error(name, f"must be a list of {n or 'some'} strings, got {value!r}")
        return tuple(value)

    def finish(self) -> None:
        """Raise for the first key of this table that nobody read."""
        for name in self.data:
            if name not in self._used:
                raise self.error(name, "unknown key; check its spelling against the documentation")


class FieldError(ValueError):
    """A cross-field check of a parameter dataclass failed (raised in `__post_init__`);
    `read_dataclass` turns it into a `ParameterError` naming the file and the dotted key."""

    def __init__(self, field: str, reason: str):
        self.field, self.reason = field, reason
        super().__init__(f"{field}: {reason}")


def param(
    unit: str = "",
    *,
    positive: bool = False,
    choices: tuple = (),
    n: int | None = None,
    kind: str = "",
    max_abs: float | None = None,
    default=dataclasses.MISSING,
):
    """A dataclass field read from TOML: its unit (for messages), whether it must be > 0,
    the allowed values, the length of a list, `kind="rotation"` for a 3x3 rotation,
    `max_abs` the largest size a value may have (a robot's part in m: no metre-long link),
    and `default` the value of a key left out (without it, the key is required)."""
    meta = {"unit": unit, "positive": positive, "choices": choices, "n": n, "kind": kind, "max_abs": max_abs}
    return dataclasses.field(metadata={"toml": meta}, default=default)


def read_dataclass(cls, table: Table, **given):
    """An instance of dataclass `cls` whose `param()` fields are read from `table` by their
    annotated types (float, int, str, tuple of floats or strs, numpy array); `given` fills
    the others. Every error names the file and the dotted key."""
    hints = typing.get_type_hints(cls)
    values = dict(given)
    for f in dataclasses.fields(cls):
        meta = f.metadata.get("toml")
        if meta is None or f.name in values:
            continue
        if f.default is not dataclasses.MISSING and not table.has(f.name):
            continue  # an optional key: the field's default
        values[f.name] = _read_field(table, f.name, hints[f.name], meta)
    try:
        return cls(**values)
    except FieldError as e:
        key = table.key(e.field) if e.field else table.prefix
        raise ParameterError(table.file, key, e.reason) from None


def _read_field(t: Table, name: str, hint, meta: dict):
    value = _read_value(t, name, hint, meta)
    top = meta.get("max_abs")
    if top is not None and np.any(np.abs(np.asarray(value, dtype=float)) > top):
        shown = np.asarray(value, dtype=float).tolist()
        raise t.error(
            name,
            f"{shown} {meta['unit']} is over {top:g} {meta['unit']} for a part of a small robot: "
            "robot.toml's lengths are in metres (millimetres here?)",
        )
    return value


def _read_value(t: Table, name: str, hint, meta: dict):
    unit = f" ({meta['unit']})" if meta["unit"] else ""
    if meta["kind"] == "rotation":
        return _rotation(t, name)
    if hint is float:
        return t.float(name, positive=meta["positive"])
    if hint is int:
        return t.int(name, choices=meta["choices"])
    if hint is str:
        return t.str(name)
    args = typing.get_args(hint)
    if hint is np.ndarray:
        return np.array(t.floats(name, meta["n"]))
    if typing.get_origin(hint) is tuple and args and args[0] is str:
        return t.strs(name, meta["n"])
    if typing.get_origin(hint) is tuple and args and args[0] is int:
        values = t.floats(name, meta["n"])
        if any(v != int(v) for v in values):
            raise t.error(name, f"must hold whole numbers, got {list(values)}")
        return tuple(int(v) for v in values)
    if typing.get_origin(hint) is tuple and args and args[0] is float:
        values = t.floats(name, meta["n"])
        if meta["positive"] and any(v <= 0.0 for v in values):
            raise t.error(name, f"must hold numbers > 0{unit}, got {list(values)}")
        return values
    raise TypeError(f"no TOML reader for field {name!r} of type {hint!r}")


def _rotation(t: Table, name: str) -> np.ndarray:
    rows = t._get(name, Table._MISSING)
    if not isinstance(rows, list) or len(rows) != 3:
        raise t.error(name, f"must be a 3x3 list of rows, got {rows!r}")
    R = np.array([Table({"r": r}, t.file).floats("r", 3) for r in rows])
    if not np.allclose(R.T @ R, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise t.error(name, f"must be a rotation matrix (orthonormal, det +1), got {R.tolist()}")
    return R
