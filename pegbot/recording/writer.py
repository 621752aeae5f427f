"""The MCAP writer: ROS 2 messages serialised as CDR (rosbags' types) into one MCAP file
(the mcap library), stamped on the wall clock: the run's start (ns since the epoch) plus
the station's time (s), each topic's stamps strictly increasing.
The caller only serialises; a thread of the writer's own compresses (zstd, which releases
the GIL) and writes. The file is written under a temporary name and moved into place when
closed, so that a path either holds a whole recording or nothing of this run."""

from __future__ import annotations

import json
import os
import queue
import threading
import time
from pathlib import Path

import numpy as np

from pegbot.exceptions import UsageError
from pegbot.interrupts import kept, shielded
from pegbot.recording.topics import LATCHED, TYPES
from pegbot.runlog import plain

EXTRA = "pegbot[record]"
# rosbag2's QoS for a latched topic (transient local: a late subscriber gets the last message)
LATCHED_QOS = (
    "- history: 3\n  depth: 0\n  reliability: 1\n  durability: 1\n"
    "  deadline:\n    sec: 2147483647\n    nsec: 4294967295\n"
    "  lifespan:\n    sec: 2147483647\n    nsec: 4294967295\n  liveliness: 1\n"
    "  liveliness_lease_duration:\n    sec: 2147483647\n    nsec: 4294967295\n"
    "  avoid_ros_namespace_conventions: false\n"
)


def have_record_extra() -> bool:
    """Whether mcap and rosbags are installed."""
    try:
        import mcap  # noqa: F401
        import rosbags  # noqa: F401
    except ImportError:
        return False
    return True


def require_record_extra(flag: str = "--record") -> None:
    """Exit 2 (UsageError) naming the extra when mcap or rosbags is missing."""
    if not have_record_extra():
        raise UsageError(f"{flag} needs the optional extra: pip install '{EXTRA}'")


def stamp_ns(t_s: float) -> int:
    """Seconds on the station's clock as integer ns (never negative)."""
    return max(0, int(round(t_s * 1e9)))


def time_msg(store, ns: int):
    """A builtin_interfaces/Time of `ns` (ns since the epoch)."""
    return store.types["builtin_interfaces/msg/Time"](sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def header(store, ns: int, frame_id: str):
    """A std_msgs/Header stamped `ns` (ns since the epoch)."""
    return store.types["std_msgs/msg/Header"](stamp=time_msg(store, ns), frame_id=frame_id)


QUEUE_MESSAGES = 32  # messages waiting for the writer's thread at most (some 50 MB of frames)


class McapRecorder:
    """One run's MCAP file at `path`; `write(topic, msg, t_s)` adds a message of the topic's
    type (topics.TYPES) stamped `stamp(t_s)`: `start_ns` (the wall clock when the run
    started, ns since the epoch; now by default) plus `t_s` (s on the station's clock),
    bumped 1 ns past the topic's last stamp when not later (its header's stamp too).
    `close()` finishes the file and moves it into place."""

    def __init__(self, path: Path | str, start_ns: int | None = None):
        from mcap.writer import Writer

        from pegbot.recording.typestore import typestore

        self.path = Path(path)
        self.start_ns = time.time_ns() if start_ns is None else int(start_ns)
        self._tmp = self.path.with_name(f".{self.path.name}.{os.getpid()}.part")
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._f = open(self._tmp, "wb")  # noqa: SIM115  (kept open for the run)
        self._w = Writer(self._f)
        self._w.start(profile="ros2", library="pegbot")
        self.store = typestore()
        self._schemas: dict[str, int] = {}
        self._channels: dict[str, int] = {}
        self._last: dict[str, int] = {}
        self.counts: dict[str, int] = {}
        self.metadata: dict[str, dict[str, str]] = {}  # MCAP metadata records, written at close
        self.set_metadata(
            "pegbot",
            start_time_ns=self.start_ns,
            start_time=time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime(self.start_ns // 1_000_000_000)),
        )
        self.closed = False
        self.error: BaseException | None = None
        self._queue: queue.Queue = queue.Queue(maxsize=QUEUE_MESSAGES)
        self._thread = threading.Thread(target=self._drain, name="mcap-writer", daemon=True)
        self._thread.start()

    def _drain(self) -> None:
        """The writer's thread: every queued message into the file, in order (the mcap
        writer is only ever used here)."""
        while True:
            item = self._queue.get()
            if item is None:
                return
            if self.error is not None:
                continue
            topic, ns, data, seq = item
            try:
                self._w.add_message(
                    self._channel(topic), log_time=ns, data=data, publish_time=ns, sequence=seq
                )
            except BaseException as e:  # kept, and raised by close()
                self.error = e

    def _channel(self, topic: str) -> int:
        if topic not in self._channels:
            typename = TYPES[topic]
            if typename not in self._schemas:
                msgdef, _ = self.store.generate_msgdef(typename, ros_version=2)
                self._schemas[typename] = self._w.register_schema(
                    name=typename, encoding="ros2msg", data=msgdef.encode()
                )
            qos = {"offered_qos_profiles": LATCHED_QOS} if topic in LATCHED else {}
            self._channels[topic] = self._w.register_channel(
                topic=topic, message_encoding="cdr", schema_id=self._schemas[typename], metadata=qos
            )
        return self._channels[topic]

    def stamp(self, t_s: float) -> int:
        """The wall-clock stamp (ns since the epoch) of `t_s` (s on the station's clock)."""
        return self.start_ns + stamp_ns(t_s)

    def write(self, topic: str, msg, t_s: float) -> int:
        """Add `msg` on `topic` at `t_s` (s on the station's clock); returns its stamp (ns
        since the epoch)."""
        if self.closed:
            return -1
        ns = max(self.stamp(t_s), self._last.get(topic, -1) + 1)
        self._last[topic] = ns
        stamp = getattr(getattr(msg, "header", None), "stamp", None)
        if stamp is not None:  # the header's stamp is the log time: it strictly increases too
            stamp.sec, stamp.nanosec = ns // 1_000_000_000, ns % 1_000_000_000
        data = bytes(self.store.serialize_cdr(msg, TYPES[topic]))
        n = self.counts.get(topic, 0)
        with shielded():  # the queue's lock is never left held by a signal
            self._queue.put((topic, ns, data, n))
        self.counts[topic] = n + 1
        return ns

    def write_json(self, topic: str, record: dict, t_s: float) -> int:
        """A std_msgs/String of `record` as JSON (numpy values made plain)."""
        String = self.store.types["std_msgs/msg/String"]
        return self.write(topic, String(data=json.dumps(plain(record))), t_s)

    def set_metadata(self, name: str, **fields) -> None:
        """Add `fields` (made strings) to the MCAP metadata record `name` (one per name,
        written when the file is finished)."""
        self.metadata.setdefault(name, {}).update({k: str(v) for k, v in fields.items()})

    def _stop(self) -> None:
        self.closed = True
        self._queue.put(None)
        self._thread.join()

    def close(self) -> Path:
        """Finish the file and move it to `path`; returns the path. An error the writer's
        thread met (a full disk) is raised here, and nothing is left at `path`."""
        if self.closed:
            return self.path
        with shielded():  # a signal now waits for the file to be whole
            self._stop()
            if self.error is not None:
                self._f.close()
                self._tmp.unlink(missing_ok=True)
                raise OSError(f"cannot write the recording {self.path}: {self.error}") from self.error
            for name, fields in self.metadata.items():
                self._w.add_metadata(name, fields)
            self._w.finish()
            self._f.flush()
            os.fsync(self._f.fileno())
            self._f.close()
            os.replace(self._tmp, self.path)
            kept("recording", self.path)
        return self.path


def image_msg(store, array: np.ndarray, encoding: str, ns: int, frame_id: str):
    """A sensor_msgs/Image of `array` (H, W[, C]) in `encoding` ("bgr8", "16UC1"), stamped
    `ns` (ns since the epoch)."""
    Image = store.types["sensor_msgs/msg/Image"]
    h, w = array.shape[:2]
    flat = np.ascontiguousarray(array).reshape(-1).view(np.uint8)
    return Image(
        header=header(store, ns, frame_id),
        height=h,
        width=w,
        encoding=encoding,
        is_bigendian=0,
        step=flat.size // h,
        data=flat,
    )
