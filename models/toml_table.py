"""Strict, typed reading of TOML tables: every key checked, every error names key and file."""

from __future__ import annotations

import math
import tomllib
from pathlib import Path
from typing import Any

from pegbot.models.exceptions import ModelFileError, ParameterError


def read_toml(path: Path | str) -> dict[str, Any]:
    """Parse a TOML file; unreadable or malformed files raise `ModelFileError`."""
    path = Path(path)
    try:
        with path.open("rb") as f:
            return tomllib.load(f)
    except OSError as e:
        raise ModelFileError(path, f"cannot read: {e.strerror or e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ModelFileError(path, f"not valid TOML: {e}") from None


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
