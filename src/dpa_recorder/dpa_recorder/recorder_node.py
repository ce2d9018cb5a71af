"""recorder_node: the DPA topics -> rosbag2 bags (MCAP by default), one complete bag per split.

    ros2 run dpa_recorder recorder_node --ros-args --params-file config/recorder.yaml -p out_dir:=bags/run1
    ros2 bag info bags/run1/split_0000

Every `discovery_period_s` it looks for the configured topics in the graph. A topic is
subscribed once it has a publisher, with a QoS that publisher can serve (reliable and
transient local where every publisher offers it, as rosbag2 adapts), raw, so the CDR bytes go
to the bag as they came. Ctrl-C / SIGTERM closes the bag; see bag_writer for what a SIGKILL
costs. A topic whose type cannot be loaded is logged and skipped, never fatal.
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
from dpa_msgs_py.node_main import run_node
from dpa_msgs_py.params import declare_parameters
from dpa_recorder.bag_writer import SplitBagWriter, SplitInfo, UnknownMessageType, bag_qos
from dpa_recorder.recorder_config import RecorderConfig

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
        self._recorded: dict[str, Any] = {}
        self._skipped: set[str] = set()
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
        self._discover()

    def _discover(self) -> None:
        with self._lock:
            if self._closed:
                return
            self.writer.tick(time.time_ns())
        types = dict(self.get_topic_names_and_types())
        for topic in self.config.topics:
            if topic in self._recorded or topic in self._skipped or topic not in types:
                continue
            publishers = self.get_publishers_info_by_topic(topic)
            if publishers:  # their QoS decides ours; a topic with subscribers only waits
                self._record(topic, types[topic], publishers)

    def _record(self, topic: str, type_names: list[str], publishers: list[Any]) -> None:
        type_name = type_names[0]
        if len(type_names) > 1:
            self.get_logger().warning(f"{topic} has several types {type_names}; recording {type_name}")
        offered = [p.qos_profile for p in publishers if p.topic_type == type_name]
        type_hash = next((str(p.topic_type_hash) for p in publishers if p.topic_type == type_name), "")
        try:
            msg_type = import_message_type(type_name)
            self.writer.add_topic(topic, type_name, [bag_qos(q) for q in offered], type_hash)
        except (ImportError, UnknownMessageType) as err:
            self._skipped.add(topic)
            self.get_logger().error(f"skipping {topic}: {err}")
            return
        qos = subscription_qos(offered)

        def on_message(data: bytes, info: dict) -> None:
            with self._lock:  # the bag may be closing in the shutdown callback
                if not self._closed:
                    self.writer.write(topic, data, info.get("received_timestamp") or time.time_ns())

        self._recorded[topic] = self.create_subscription(msg_type, topic, on_message, qos, raw=True)
        self.get_logger().info(
            f"recording {topic} ({type_name}, {qos.reliability.name.lower()}, {qos.durability.name.lower()}) "
            f"from {len(offered)} publisher(s)"
        )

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
