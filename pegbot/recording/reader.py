"""Reading a recording back (rosbags' AnyReader): its topics and messages in stamp order,
decoded into numpy images, joint angles and the JSON records, on the station's clock (s from
the run's start, which the file's metadata record "pegbot" gives; 0 in files before it)."""

from __future__ import annotations

import json
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from pegbot.exceptions import UsageError
from pegbot.recording import topics as T


def decode_image(msg) -> np.ndarray:
    """A sensor_msgs/Image (bgr8 or 16UC1) as (H, W, 3) uint8 or (H, W) uint16."""
    data = np.asarray(msg.data, dtype=np.uint8)
    if msg.encoding == "bgr8":
        return data.reshape(msg.height, msg.step)[:, : 3 * msg.width].reshape(msg.height, msg.width, 3)
    if msg.encoding == "16UC1":
        dt = np.dtype(">u2" if msg.is_bigendian else "<u2")
        rows = data.reshape(msg.height, msg.step)[:, : 2 * msg.width]
        return rows.copy().view(dt).reshape(msg.height, msg.width).astype(np.uint16)
    raise ValueError(f"image encoding {msg.encoding!r}: pegbot reads bgr8 and 16UC1")


@dataclass
class Message:
    topic: str
    msgtype: str
    log_time_ns: int
    msg: object
    start_ns: int = 0

    @property
    def t(self) -> float:
        """The message's log time (s on the station's clock: from the run's start)."""
        return (self.log_time_ns - self.start_ns) * 1e-9


class Recording:
    """A recording (MCAP) opened for reading; `messages(topics)` decodes them in stamp order.
    A file that is missing or not a recording is a UsageError (exit 2)."""

    def __init__(self, path: Path | str):
        self.path = Path(path)
        if self.path.is_dir():
            raise UsageError(f"recording {self.path}: a folder, not an MCAP file")
        if self.path.exists() and not self.path.is_file():
            raise UsageError(f"recording {self.path}: not a regular file (a pipe or a device?)")
        if not self.path.is_file():
            raise UsageError(f"recording {self.path}: no such file")
        try:
            from rosbags.highlevel import AnyReader
        except ImportError:
            raise UsageError(
                "reading a recording needs the optional extra: pip install 'pegbot[record]'"
            ) from None
        from pegbot.recording.typestore import typestore

        if self.path.suffix.lower() != ".mcap":
            raise UsageError(f"recording {self.path}: not an MCAP file (.mcap)")
        try:
            self._reader = AnyReader([self.path], default_typestore=typestore())
            self._reader.open()
        except Exception as e:  # rosbags raises its own errors for anything unreadable
            raise UsageError(f"recording {self.path}: not an MCAP recording ({e})") from None
        self.metadata = self._metadata()
        self.start_ns = int(self.metadata.get("pegbot", {}).get("start_time_ns", 0))

    def _metadata(self) -> dict[str, dict[str, str]]:
        """The file's MCAP metadata records by name (none in files written before them)."""
        from mcap.reader import make_reader

        with open(self.path, "rb") as f:
            try:
                return {m.name: dict(m.metadata) for m in make_reader(f).iter_metadata()}
            except Exception:  # a file whose summary is torn still reads its messages
                return {}

    def __enter__(self) -> Recording:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        self._reader.close()

    @property
    def topics(self) -> dict[str, str]:
        """Every topic and its message type."""
        return {c.topic: c.msgtype for c in self._reader.connections}

    def messages(self, topics: tuple[str, ...] | None = None) -> Iterator[Message]:
        conns = [c for c in self._reader.connections if topics is None or c.topic in topics]
        if not conns:
            return  # rosbags reads an empty list of connections as all of them
        for c, ns, raw in self._reader.messages(connections=conns):
            yield Message(c.topic, c.msgtype, ns, self._reader.deserialize(raw, c.msgtype), self.start_ns)

    def json_records(self, topic: str) -> list[dict]:
        """The JSON records of a std_msgs/String topic (events, serial, detections); a
        UsageError naming the message where one is not a JSON record."""
        records = []
        for n, m in enumerate(self.messages((topic,)), 1):
            try:
                records.append(json.loads(m.msg.data))
            except (ValueError, AttributeError):
                raise UsageError(
                    f"recording {self.path}: message {n} on {topic} is not a JSON record (not pegbot's)"
                ) from None
        return records

    def model(self) -> dict | None:
        """The model the run was recorded with (`station.model_record`), if it was recorded."""
        records = self.json_records(T.PARAMS)
        return records[-1] if records else None

    def frames(self) -> Iterator[tuple[float, np.ndarray, np.ndarray | None]]:
        """(t s, colour BGR, depth counts or None) of every recorded frame, in order; a
        frame's depth is the depth message of the same stamp."""
        pending: dict[int, list] = {}
        for m in self.messages((T.COLOR, T.DEPTH)):
            ns = m.log_time_ns
            for k in sorted(k for k in pending if k < ns):
                color, depth = pending.pop(k)
                if color is not None:
                    yield (k - self.start_ns) * 1e-9, color, depth
            slot = pending.setdefault(ns, [None, None])
            slot[0 if m.topic == T.COLOR else 1] = decode_image(m.msg)
        for k in sorted(pending):
            if pending[k][0] is not None:
                yield (k - self.start_ns) * 1e-9, pending[k][0], pending[k][1]


class RecordingCameraSource:
    """A recording's frames as a camera (`pegbot run --camera RUN.mcap`): each read gives the
    next recorded frame (colour BGR, depth m in the recording's Z16 unit), None after the
    last; not in real time. Stamps are the station's to give."""

    name = "recording"

    def __init__(self, path: Path | str):
        from pegbot.models.depth import z16_depth_m

        self.recording = Recording(path)
        model = self.recording.model() or {}
        self._unit = float(model.get("depth_unit_m", 0.001))
        self._to_m = z16_depth_m
        self._frames = self.recording.frames()
        self.count = 0

    def read(self, timeout_s: float = 1.0):
        from pegbot.perception.sources import Frame

        item = next(self._frames, None)
        if item is None:
            return None
        t, color, counts = item
        self.count += 1
        depth = None if counts is None else self._to_m(counts, self._unit)
        return Frame(color, depth, t, "recording")

    def close(self) -> None:
        self._frames = iter(())
        self.recording.close()
