"""recorder_node: the DPA topics -> rosbag2 bags (MCAP by default), one complete bag per split.

    ros2 run dpa_recorder recorder_node --ros-args --params-file config/recorder.yaml -p out_dir:=bags/run1
    ros2 bag info bags/run1/split_0000

The DPA topics it is configured with (those of `dpa_msgs_py.contract`, whose types and QoS
are fixed) are subscribed at start, before any publisher exists: DDS matches a publisher that
comes later at once, so its first messages reach the bag (a subscription made when a
discovery tick finds the publisher would miss what it sent before, such as a learner's first
updates). Every `discovery_period_s` it looks at the configured topics in the graph. One not
subscribed yet (not a DPA topic) is subscribed once it has a publisher, with a QoS that
publisher can serve (reliable and transient local where every publisher offers it, as
rosbag2 adapts). One whose publishers cannot serve its subscription's QoS (a volatile
`ros2 topic pub` of /dpa/task) is subscribed again with what they offer. A topic's type never
changes once known: a DPA topic has the contract's, another the one it entered the bag with; a
publisher of another type is logged and left out. Messages go
to the bag raw, the CDR bytes as they came; a topic enters the bag with its first message,
with the offered QoS of its publishers then. Ctrl-C / SIGTERM closes the bag; see bag_writer
for what a SIGKILL costs. A topic whose type cannot be loaded is logged and skipped, never
fatal.
"""

from __future__ import annotations

import importlib
import sys
import threading
import time
from typing import Any

import rclpy
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from dpa_msgs_py import contract
from dpa_msgs_py.params import declare_parameters
from dpa_recorder.bag_writer import SplitBagWriter, SplitInfo, UnknownMessageType, bag_qos
from dpa_recorder.recorder_config import RecorderConfig
from dpa_runtime.node_main import run_node

MIN_DEPTH = 100  # the recorder's queue: room for bursts (an episode batch, a latched backlog)


def import_message_type(type_name: str) -> type:
    """'pkg/msg/Name' -> the Python class (what rosidl_runtime_py's get_message does)."""
    parts = type_name.split("/")
    if len(parts) != 3 or parts[1] != "msg":
        raise ImportError(f"{type_name!r} is not a message type name like 'std_msgs/msg/String'")
    try:
        return getattr(importlib.import_module(f"{parts[0]}.msg"), parts[2])
    except (ImportError, AttributeError) as err:
        raise ImportError(f"cannot import {type_name}: {err}") from None


def serves(offered: QoSProfile, requested: QoSProfile) -> bool:
    """Whether what publishers offer serves a subscription's request (DDS's matching rule for
    reliability and durability: an offer at least as strong as the request)."""
    reliable = offered.reliability == ReliabilityPolicy.RELIABLE
    latched = offered.durability == DurabilityPolicy.TRANSIENT_LOCAL
    return (reliable or requested.reliability != ReliabilityPolicy.RELIABLE) and (
        latched or requested.durability != DurabilityPolicy.TRANSIENT_LOCAL
    )


def subscription_qos(offered: list[Any]) -> QoSProfile:
    """The strongest QoS that every publisher serves: reliable / transient local only where all
    offer it (a stricter request than an offer gets nothing)."""
    reliable = all(p.reliability == ReliabilityPolicy.RELIABLE for p in offered)
    latched = all(p.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max([MIN_DEPTH, *(p.depth for p in offered)]),
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


class RecorderNode(Node):
    def __init__(self, **node_kwargs) -> None:
        super().__init__(contract.RECORDER_NODE.name, **node_kwargs)
        self.config = declare_parameters(self, RecorderConfig)
        cfg = self.config
        cfg.validate()
        self.writer = SplitBagWriter(
            cfg.run_dir(),
            cfg.storage,
            cfg.split_bytes,
            cfg.split_seconds,
            cfg.repeat_latched,
            on_split_closed=self._on_split_closed,
            append=cfg.append,
        )
        self._recorded: dict[str, tuple[Any, str, QoSProfile]] = {}  # topic: (subscription, type, QoS)
        self._skipped: set[str] = set()
        self._warned: dict[str, list[str]] = {}  # topic: the other types last warned about
        self._closed = False
        self._lock = threading.Lock()
        # Ctrl-C shuts the context down first: the bag is closed right then, before any teardown.
        self.context.on_shutdown(self.close_bag)
        self.create_timer(cfg.discovery_period_s, self._discover)
        limits = [
            text
            for text, on in (
                (f"{cfg.split_bytes} bytes", cfg.split_bytes),
                (f"{cfg.split_seconds:g} s", cfg.split_seconds),
            )
            if on
        ]
        self.get_logger().info(
            f"recording {cfg.topics} to {self.writer.out_dir} ({cfg.storage}, "
            f"new split after {' or '.join(limits) or 'never'})"
        )
        for topic in cfg.topics:
            if (known := contract.TOPICS.get(topic)) is not None:
                qos = known.qos
                qos.depth = max(MIN_DEPTH, qos.depth)  # room for bursts, as for a discovered topic
                self._subscribe(topic, known.type_name, qos, "with the contract's QoS, before any publisher")
        self._discover()

    def _discover(self) -> None:
        with self._lock:
            if self._closed:
                return
            self.writer.tick(time.time_ns())
        types = dict(self.get_topic_names_and_types())
        for topic in self.config.topics:
            if topic in self._skipped:
                if topic in self._recorded:  # refused by the bag on its first message
                    self.destroy_subscription(self._recorded.pop(topic)[0])
                continue
            if topic not in types:
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if not publishers:  # their QoS decides ours; a topic with subscribers only waits
                continue
            type_name = self._type_to_record(topic, types[topic])
            if type_name is None:
                continue
            served = subscription_qos([p.qos_profile for p in publishers if p.topic_type == type_name])
            if topic not in self._recorded:
                self._subscribe(topic, type_name, served, f"from {len(publishers)} publisher(s)")
                continue
            _, subscribed_type, subscribed_qos = self._recorded[topic]
            if subscribed_type != type_name or not serves(served, subscribed_qos):
                self.destroy_subscription(self._recorded.pop(topic)[0])
                self._subscribe(topic, type_name, served, "again: its publishers cannot serve what it had")

    def _type_to_record(self, topic: str, published: list[str]) -> str | None:
        """The type to subscribe `topic` with, of those its publishers have: a DPA topic's is
        the contract's, and a topic in the bag keeps the type it entered with (one connection
        has one type: another type's bytes under it would be unreadable). Another topic takes
        the first. None: no publisher has the type kept; wait for one."""
        with self._lock:
            entered = self.writer.topics.get(topic)
        known = contract.TOPICS.get(topic)
        kept = entered.msgtype if entered else known.type_name if known else published[0]
        others = [t for t in published if t != kept]
        if others and self._warned.get(topic) != others:  # once per change, not every tick
            self._warned[topic] = others
            self.get_logger().warning(f"{topic} also has type(s) {others}; keeping {kept}")
        return kept if kept in published else None

    def _subscribe(self, topic: str, type_name: str, qos: QoSProfile, why: str) -> None:
        try:
            msg_type = import_message_type(type_name)
        except ImportError as err:
            self._skipped.add(topic)
            self.get_logger().error(f"skipping {topic}: {err}")
            return

        def on_message(data: bytes, info: dict) -> None:
            with self._lock:  # the bag may be closing in the shutdown callback
                if self._closed or topic in self._skipped:
                    return
                if topic not in self.writer.topics and not self._add_to_bag(topic, type_name, qos):
                    return
                self.writer.write(topic, data, info.get("received_timestamp") or time.time_ns())

        subscription = self.create_subscription(msg_type, topic, on_message, qos, raw=True)
        self._recorded[topic] = (subscription, type_name, qos)
        self.get_logger().info(
            f"recording {topic} ({type_name}, {qos.reliability.name.lower()}, "
            f"{qos.durability.name.lower()}) {why}"
        )

    def _add_to_bag(self, topic: str, type_name: str, qos: QoSProfile) -> bool:
        """The topic into the bag at its first message, with its publishers' offered QoS and
        type hash (our own QoS where the publisher is gone already); False: refused, skipped."""
        publishers = [p for p in self.get_publishers_info_by_topic(topic) if p.topic_type == type_name]
        offered = [p.qos_profile for p in publishers] or [qos]
        type_hash = next((str(p.topic_type_hash) for p in publishers), "")
        try:
            self.writer.add_topic(topic, type_name, [bag_qos(q) for q in offered], type_hash)
        except UnknownMessageType as err:
            self._skipped.add(topic)
            self.get_logger().error(f"skipping {topic}: {err}")
            return False
        self.get_logger().info(f"{topic}: first message, into the bag")
        return True

    def _log(self):
        # After Ctrl-C rclpy has shut the context down before we close the bag: the node's
        # logger would fail to publish to /rosout, so the last words go to the console only.
        return (
            self.get_logger()
            if self.context.ok()
            else rclpy.logging.get_logger(f"{contract.RECORDER_NODE.name}.shutdown")
        )

    def _on_split_closed(self, split: SplitInfo) -> None:
        self._log().info(f"{split.path.name} complete: {split.messages} messages, {split.bytes} bytes")

    def close_bag(self) -> None:
        with self._lock:
            if self._closed:
                return
            self._closed = True  # close the bag first: nothing else here is worth more
            self.writer.close()
        self._log().info(f"closed {self.writer.out_dir}: {len(self.writer.splits)} split(s)")

    def destroy_node(self) -> None:
        self.close_bag()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node("recorder_node", RecorderNode, args)


if __name__ == "__main__":
    sys.exit(main())
