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


# the spec's fields that do not change what an episode is: where its files go, whether they
# are kept, how they travel, and how many episodes the sweep has (a sweep grows)
NOT_IDENTITY = ("episodes", "out_dir", "record", "ship_files")
SWEEP_KEY = "sweep"
# options renamed since sweeps were first saved (old -> new): a saved sweep reads as it was,
# and its id, hashed under the old names, stays its own
RENAMED_KEYS = {"servo_mode": "visual_mode"}
RENAMED_APPROACHES = {"servo": "visual"}
# options added since sweeps were first saved, and their defaults: hashed only when set
ADDED_KEYS = {"task": None}


def _under_old_names(data: dict) -> dict:
    """`data` (spec_to_json's) with the renamed options under their old names."""
    old_key = {new: prev for prev, new in RENAMED_KEYS.items()}
    old = {old_key.get(k, k): v for k, v in data.items()}
    old_of = {new: prev for prev, new in RENAMED_APPROACHES.items()}
    if "approach" in old:
        old["approach"] = old_of.get(old["approach"], old["approach"])
    return old


def _under_new_names(data: dict) -> dict:
    """A saved spec's `data` with the renamed options under their new names."""
    new = {RENAMED_KEYS.get(k, k): v for k, v in data.items()}
    if "approach" in new:
        new["approach"] = RENAMED_APPROACHES.get(new["approach"], new["approach"])
    return new


def spec_to_json(spec: EvalSpec) -> dict:
    data = dataclasses.asdict(spec)
    data["base"] = scenario_to_toml(spec.base)
    return data


def sweep_id(spec: EvalSpec) -> str:
    """The sweep's identity: a hash of the options that decide its episodes' draws and
    runs (everything but NOT_IDENTITY), so a record or spec of another sweep is told apart."""
    import hashlib

    data = {k: v for k, v in _under_old_names(spec_to_json(spec)).items() if k not in NOT_IDENTITY}
    for key, default in ADDED_KEYS.items():  # a sweep saved before the key keeps its id
        if data.get(key) == default:
            data.pop(key)
    return hashlib.sha256(json.dumps(data, sort_keys=True).encode()).hexdigest()[:16]


def spec_from_json(data: dict, path: Path) -> EvalSpec:
    import tomllib

    if not isinstance(data, dict):
        raise UsageError(f"{path}: not a pegbot eval spec (not a JSON object)")
    data = _under_new_names(dict(data))
    stored_id = data.pop(SWEEP_KEY, None)
    fields = {f.name for f in dataclasses.fields(EvalSpec)}
    unknown = sorted(set(data) - fields)
    if unknown:
        raise UsageError(f"{path}: not a pegbot eval spec (unknown keys {unknown})")
    required = [
        f.name
        for f in dataclasses.fields(EvalSpec)
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    ]
    missing = sorted(set(required) - set(data))
    if missing or "base" not in data:
        raise UsageError(f"{path}: not a pegbot eval spec (missing keys {missing or ['base']})")
    data["base"] = scenario_from_dict(tomllib.loads(data["base"]), path)
    spec = EvalSpec(**data)
    if stored_id is not None and stored_id != sweep_id(spec):
        raise UsageError(
            f"{path}: its options were edited after the sweep started (sweep {stored_id}, the options "
            f"give {sweep_id(spec)}): restore it or start a new sweep with --out"
        )
    return spec


class Journal:
    """DIR/episodes.jsonl and DIR/spec.json of one sweep. Each record carries the sweep's
    id; a last line cut short by a kill is cut off (and synced) before the next append, and
    any other line that is not one of this sweep's records is refused with its number."""

    def __init__(self, folder: Path | str):
        self.folder = Path(folder)
        self.path = self.folder / JOURNAL
        self._f = None
        self._id: str | None = None

    def saved_spec(self) -> EvalSpec:
        """The spec the sweep in this folder was started with (UsageError when there is none)."""
        path = self.folder / SPEC
        if not path.is_file():
            raise UsageError(
                f"--resume {self.folder}: no {SPEC} there (not a folder `pegbot eval --out` wrote)"
            )
        try:
            return spec_from_json(json.loads(path.read_text()), path)
        except (ValueError, TypeError, KeyError, AttributeError) as e:
            raise UsageError(f"{path}: not a pegbot eval spec ({e})") from None

    def start(self, spec: EvalSpec) -> None:
        """Cut off a torn last line (synced), write spec.json (atomically) and open the
        journal for appending."""
        self.folder.mkdir(parents=True, exist_ok=True)
        self._id = sweep_id(spec)
        self._cut_torn_tail()
        tmp = self.folder / f".{SPEC}.{os.getpid()}.tmp"
        tmp.write_text(json.dumps({**spec_to_json(spec), SWEEP_KEY: self._id}, indent=2))
        os.replace(tmp, self.folder / SPEC)
        self._f = open(self.path, "a", buffering=1)  # noqa: SIM115  (kept open for the sweep)

    def _cut_torn_tail(self) -> None:
        if not self.path.is_file():
            return
        data = self.path.read_bytes()
        keep = data.rfind(b"\n") + 1
        if keep == len(data):
            return
        with open(self.path, "r+b") as f:
            f.truncate(keep)
            f.flush()
            os.fsync(f.fileno())

    def finished(self, spec: EvalSpec) -> list[dict]:
        """The records of `spec`'s sweep so far, one an episode (the first of an index); a
        last line without its newline (cut short by a kill) is left out, that episode runs
        again. UsageError, with its line number, for any other line that is not a record of
        this sweep (not JSON, no episode index of the sweep, another sweep's id)."""
        if not self.path.is_file():
            return []
        data = self.path.read_bytes()
        lines = data.split(b"\n")
        complete = lines[:-1]  # the last item is b"" after a newline, or the torn line
        ident = sweep_id(spec)
        seen: dict[int, dict] = {}
        for number, line in enumerate(complete, 1):
            if not line.strip():
                continue
            where = f"{self.path}: line {number}"
            try:
                rec = json.loads(line)
            except ValueError:
                raise UsageError(
                    f"{where} is not JSON: the journal was edited or damaged; remove that line to run "
                    "its episode again"
                ) from None
            episode = rec.get("episode") if isinstance(rec, dict) else None
            if type(episode) is not int or not 0 <= episode < spec.episodes:
                raise UsageError(
                    f"{where}: not an episode record of this sweep (episode {episode!r}, the sweep has "
                    f"0 to {spec.episodes - 1}); remove that line"
                )
            other = rec.get(SWEEP_KEY)
            if other is not None and other != ident:
                raise UsageError(
                    f"{where}: a record of another sweep ({other}; {SPEC} is sweep {ident}): "
                    "the journal and its spec do not belong together"
                )
            seen.setdefault(episode, rec)
        return [seen[i] for i in sorted(seen)]

    def append(self, record: dict) -> None:
        if self._f is None:
            return
        self._f.write(json.dumps({**record, SWEEP_KEY: self._id}) + "\n")
        self._f.flush()
        os.fsync(self._f.fileno())

    def close(self) -> None:
        if self._f is not None:
            self._f.close()
            self._f = None
