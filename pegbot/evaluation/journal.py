"""The sweep's journal: every finished episode appended to DIR/episodes.jsonl at once
(flushed and synced), and the sweep's spec beside it (DIR/spec.json), so that a sweep
killed at any point loses no episode that finished and `eval --resume DIR` runs only the
missing ones, with the same draws."""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

from pegbot.evaluation.episodes import EvalSpec
from pegbot.exceptions import UsageError
from pegbot.models.scenario import scenario_from_dict, scenario_to_toml

JOURNAL = "episodes.jsonl"
SPEC = "spec.json"


def spec_to_json(spec: EvalSpec) -> dict:
    data = dataclasses.asdict(spec)
    data["base"] = scenario_to_toml(spec.base)
    return data


def spec_from_json(data: dict, path: Path) -> EvalSpec:
    import tomllib

    fields = {f.name for f in dataclasses.fields(EvalSpec)}
    unknown = sorted(set(data) - fields)
    if unknown:
        raise UsageError(f"{path}: not a pegbot eval spec (unknown keys {unknown})")
    data = dict(data)
    data["base"] = scenario_from_dict(tomllib.loads(data["base"]), path)
    return EvalSpec(**data)


class Journal:
    """DIR/episodes.jsonl and DIR/spec.json of one sweep."""

    def __init__(self, folder: Path | str):
        self.folder = Path(folder)
        self.path = self.folder / JOURNAL
        self._f = None

    def saved_spec(self) -> EvalSpec:
        """The spec the sweep in this folder was started with (UsageError when there is none)."""
        path = self.folder / SPEC
        if not path.is_file():
            raise UsageError(
                f"--resume {self.folder}: no {SPEC} there (not a folder `pegbot eval --out` wrote)"
            )
        try:
            return spec_from_json(json.loads(path.read_text()), path)
        except (ValueError, TypeError, KeyError) as e:
            raise UsageError(f"{path}: not a pegbot eval spec ({e})") from None

    def start(self, spec: EvalSpec) -> None:
        """Write spec.json (atomically) and open the journal for appending."""
        self.folder.mkdir(parents=True, exist_ok=True)
        tmp = self.folder / f".{SPEC}.{os.getpid()}.tmp"
        tmp.write_text(json.dumps(spec_to_json(spec), indent=2))
        os.replace(tmp, self.folder / SPEC)
        self._f = open(self.path, "a", buffering=1)  # noqa: SIM115  (kept open for the sweep)

    def finished(self) -> list[dict]:
        """The episodes recorded so far, each once (the first record of an index kept); a
        last line cut short by a kill is left out."""
        if not self.path.is_file():
            return []
        seen: dict[int, dict] = {}
        for line in self.path.read_text().splitlines():
            try:
                rec = json.loads(line)
            except ValueError:
                continue  # a line the kill cut short: that episode runs again
            if isinstance(rec, dict) and isinstance(rec.get("episode"), int):
                seen.setdefault(rec["episode"], rec)
        return [seen[i] for i in sorted(seen)]

    def append(self, record: dict) -> None:
        if self._f is None:
            return
        self._f.write(json.dumps(record) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None
