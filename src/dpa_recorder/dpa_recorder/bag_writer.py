"""SplitBagWriter: raw CDR messages -> a run folder holding one complete rosbag2 bag per split.

    OUT/split_0000/metadata.yaml  OUT/split_0000/split_0000.mcap
    OUT/split_0001/metadata.yaml  OUT/split_0001/split_0001.mcap
    OUT/split_0002/               OUT/split_0002/split_0002.mcap    <- being written (no metadata.yaml)

Why a folder of bags and not rosbag2's own splitting (one bag, many files, one metadata.yaml):
rosbag2 writes that metadata.yaml when the bag is closed, so a run that is SIGKILLed (the OOM
killer, a cluster's time limit, `kill -9`) leaves a bag that tools refuse until it is
re-indexed. Here each split is closed (storage index, footer, metadata.yaml) before the next
is opened, so every completed split is a bag of its own that `ros2 bag info`, rosbags'
AnyReader, the `mcap` tools and Foxglove open as is; `AnyReader([split paths])` reads a whole
run in time order.

What a SIGKILL costs: the split being written, at most `split_bytes` / `split_seconds` of data.
It has no metadata.yaml (rosbags writes it last, atomically by rename), and that is the test
for an incomplete split: readers skip split folders without one. Its data may be partly
recoverable: an MCAP split holds every 1 MiB chunk finished before the kill (`mcap recover`,
then `ros2 bag reindex`); a sqlite3 split commits only when closed, so it is empty. A split
is also closed when it is due by time and no message comes (`tick`), so a topic going quiet
does not leave data exposed in an open split.

Latched topics: a transient-local topic such as /dpa/task publishes once per change, so only
the split it changed in would know the current task. With `repeat_latched` the last message
of each latched topic is written again at the start of every new split, with its original
receive time: a message on the same topic with the same timestamp as one in an earlier split
is such a repeat (drop it when reading several splits together).

Timestamps are receive times (ns since the epoch), as rosbag2 records them; splitting by
time uses them too. No ROS import here: the node hands over bytes, type names and QoS.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability, QosTime
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from dpa_msgs_py.contract import BAG_METADATA_FILE, SPLIT_PREFIX

BAG_VERSION = 9  # rosbag2's metadata version in Jazzy
STORAGE_PLUGINS = {"mcap": StoragePlugin.MCAP, "sqlite3": StoragePlugin.SQLITE3}


class UnknownMessageType(ValueError):
    """A bag stores each type's definition; the typestore has none for this type."""


@dataclass(frozen=True)
class SplitInfo:
    """A completed split: a bag of its own."""

    index: int
    path: Path
    messages: int
    bytes: int


@dataclass
class _Topic:
    name: str
    msgtype: str
    qos: list[Qos]
    latched: bool
    last: tuple[bytes, int] | None = None  # (data, receive ns) of the latest message


def bag_qos(profile: Any) -> Qos:
    """An rclpy QoSProfile (as `get_publishers_info_by_topic` reports it) -> rosbags' Qos.

    Duck-typed so this module stays ROS-free; the policy enums share rmw's integer values.
    Infinite durations stay rmw's infinity (9223372036 s 854775807 ns), as rosbag2 writes it.
    """

    def time(duration: Any) -> QosTime:
        return QosTime(*divmod(int(duration.nanoseconds), 10**9))

    return Qos(
        QosHistory(int(profile.history)),
        int(profile.depth),
        QosReliability(int(profile.reliability)),
        QosDurability(int(profile.durability)),
        time(profile.deadline),
        time(profile.lifespan),
        QosLiveliness(int(profile.liveliness)),
        time(profile.liveliness_lease_duration),
        bool(profile.avoid_ros_namespace_conventions),
    )


def is_latched(offered: Sequence[Qos]) -> bool:
    """Every publisher offers transient local (a late subscriber gets the last message)."""
    return bool(offered) and all(q.durability == QosDurability.TRANSIENT_LOCAL for q in offered)


def completed_splits(out_dir: str | Path) -> list[Path]:
    """The split folders of a run that are complete bags (have metadata.yaml), in order."""
    return sorted(p for p in Path(out_dir).glob(f"{SPLIT_PREFIX}*") if (p / BAG_METADATA_FILE).is_file())


class SplitBagWriter:
    def __init__(
        self,
        out_dir: str | Path,
        storage: str = "mcap",
        split_bytes: int = 0,
        split_seconds: float = 0.0,
        repeat_latched: bool = True,
        on_split_closed: Callable[[SplitInfo], None] | None = None,
        append: bool = False,
    ) -> None:
        """`append`: `out_dir` may hold earlier splits of this run (a recorder started again
        after a crash); they are left as they are and the new ones are numbered after them."""
        if storage not in STORAGE_PLUGINS:
            raise ValueError(f"storage must be one of {list(STORAGE_PLUGINS)}, got {storage!r}")
        if split_bytes < 0 or not (math.isfinite(split_seconds) and split_seconds >= 0):
            raise ValueError(
                f"split_bytes and split_seconds must be >= 0 (0: no limit), got {split_bytes}, "
                f"{split_seconds}"
            )
        self.out_dir = Path(out_dir)
        numbers = (
            [p.name[len(SPLIT_PREFIX) :] for p in self.out_dir.glob(f"{SPLIT_PREFIX}*")] if append else []
        )
        earlier = sorted(int(n) for n in numbers if n.isdigit())
        if (
            not append
            and self.out_dir.exists()
            and (not self.out_dir.is_dir() or any(self.out_dir.iterdir()))
        ):
            raise ValueError(
                f"out_dir {self.out_dir} exists and is not an empty folder; a run is never overwritten"
            )
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self.plugin = STORAGE_PLUGINS[storage]
        self.split_bytes = split_bytes
        self.split_ns = int(split_seconds * 1e9)
        self.repeat_latched = repeat_latched
        self.on_split_closed = on_split_closed
        self.typestore = get_typestore(Stores.ROS2_JAZZY)  # not LATEST, which is Kilted
        self.topics: dict[str, _Topic] = {}
        self.splits: list[SplitInfo] = []  # completed ones
        self._writer: Writer | None = None
        self._connections: dict[str, Any] = {}
        # after the earlier splits, complete or not (an unfinished one stays as the crash left it)
        self._index = earlier[-1] + 1 if earlier else 0
        self._started_ns = 0
        self._messages = 0
        self._bytes = 0

    # --- topics ---------------------------------------------------------------------------

    def add_topic(
        self, name: str, msgtype: str, offered_qos: Sequence[Qos] = (), type_hash: str = ""
    ) -> None:
        """Register a topic ('pkg/msg/Name' type) with its publishers' offered QoS profiles.

        `type_hash` is the publisher's RIHS01 hash of the type, if it told us: a type whose
        definition differs from the typestore's is refused, since the bag would describe the
        bytes with the wrong definition.
        """
        if name in self.topics:
            raise ValueError(f"topic {name} is already recorded")
        if msgtype not in self.typestore.types:
            raise UnknownMessageType(
                f"{name}: type {msgtype!r} is not in the ROS 2 Jazzy typestore; not recorded"
            )
        known = self.typestore.hash_rihs01(msgtype)
        told = type_hash.startswith("RIHS01_") and type_hash.removeprefix("RIHS01_").strip(
            "0"
        )  # not rmw's "no hash"
        if told and type_hash != known:
            raise UnknownMessageType(
                f"{name}: the publisher's {msgtype} (hash {type_hash}) is not Jazzy's ({known}); not recorded"
            )
        topic = _Topic(name, msgtype, list(offered_qos), is_latched(offered_qos))
        self.topics[name] = topic
        if self._writer is not None:
            self._connect(topic)

    def _connect(self, topic: _Topic) -> None:
        assert self._writer is not None
        self._connections[topic.name] = self._writer.add_connection(
            topic.name,
            topic.msgtype,
            typestore=self.typestore,
            offered_qos_profiles=topic.qos,
        )

    # --- writing --------------------------------------------------------------------------

    @property
    def current_path(self) -> Path | None:
        """The split being written (None between splits: the next message opens one)."""
        return None if self._writer is None else self._writer.path

    def write(self, topic: str, data: bytes, receive_ns: int) -> None:
        """Write one serialized (CDR) message, opening and closing splits as they fall due."""
        entry = self.topics.get(topic)
        if entry is None:
            raise ValueError(f"topic {topic} was not added (add_topic) before writing")
        try:
            self.tick(receive_ns)
            if self._writer is None:
                self._open(receive_ns)
            self._put(topic, data, receive_ns)
        except OSError as err:  # no space left, a file-size limit: say which split
            raise OSError(err.errno, err.strerror, str(self.current_path() or self.out_dir)) from err
        if entry.latched:
            entry.last = (bytes(data), receive_ns)
        if self.split_bytes and self._bytes >= self.split_bytes:
            self._close()

    def tick(self, now_ns: int) -> None:
        """Close the current split if it is due by time (call it now and then when idle)."""
        if self._writer is not None and self.split_ns and now_ns - self._started_ns >= self.split_ns:
            self._close()

    def close(self) -> None:
        """Close the current split (index, footer, metadata.yaml). Safe to call twice."""
        if self._writer is not None:
            self._close()

    def _put(self, topic: str, data: bytes, stamp_ns: int) -> None:
        assert self._writer is not None
        self._writer.write(self._connections[topic], stamp_ns, data)
        self._messages += 1
        self._bytes += len(data)

    def _open(self, now_ns: int) -> None:
        path = self.out_dir / f"{SPLIT_PREFIX}{self._index:04d}"
        writer = Writer(path, version=BAG_VERSION, storage_plugin=self.plugin)
        writer.open()  # only an opened split is ours to close: a stop during open() leaves none
        self._writer = writer
        self._connections.clear()
        self._started_ns, self._messages, self._bytes = now_ns, 0, 0
        for topic in self.topics.values():
            self._connect(topic)
        if self.repeat_latched:
            for topic in self.topics.values():
                if topic.last is not None:
                    self._put(topic.name, *topic.last)

    def _close(self) -> None:
        writer, self._writer = self._writer, None
        assert writer is not None
        writer.close()
        info = SplitInfo(self._index, writer.path, self._messages, self._bytes)
        self.splits.append(info)
        self._index += 1
        if self.on_split_closed is not None:
            self.on_split_closed(info)

    def __enter__(self) -> SplitBagWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
