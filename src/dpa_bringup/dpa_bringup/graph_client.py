"""An in-process rclpy node with its own Context, spun in a background thread.

The `dpa` command (task switching, the demo, benchmarks) and the tests use it to talk to
real nodes over DDS: subscribe and collect, publish, call a Trigger service, wait.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions
from std_srvs.srv import Trigger

from dpa_msgs_py.contract import Topic, service_qos


class GraphClient:
    def __init__(self, name: str, domain_id: int | None = None) -> None:
        # Discovery stays on this machine; set before rclpy reads it at init.
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        self.context = Context()
        # No rclpy signal handlers: Ctrl-C is the command's own (KeyboardInterrupt), not a
        # silent shutdown of this context while the command goes on.
        options = {"signal_handler_options": SignalHandlerOptions.NO}
        if domain_id is None:
            rclpy.init(context=self.context, **options)
        else:
            rclpy.init(context=self.context, domain_id=domain_id, **options)
        self.node = Node(name, context=self.context)
        self._executor = SingleThreadedExecutor(context=self.context)
        self._executor.add_node(self.node)
        self._lock = threading.Lock()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self) -> None:
        while self.context.ok():
            try:
                self._executor.spin_once(timeout_sec=0.05)
            except Exception:  # context shut down under us: the loop ends
                if self.context.ok():
                    raise

    # --- topics ---------------------------------------------------------------------------

    def collect(self, topic: Topic, convert: Callable[[Any], Any] | None = None) -> list[Any]:
        """A list that fills with every message (converted, if asked) that arrives on `topic`."""
        received: list[Any] = []

        def on_msg(msg: Any) -> None:
            with self._lock:
                received.append(convert(msg) if convert else msg)

        self.node.create_subscription(topic.msg_type, topic.name, on_msg, topic.reader_qos)
        return received

    def publisher(self, topic: Topic):
        return self.node.create_publisher(topic.msg_type, topic.name, topic.qos)

    def wait_for(self, predicate: Callable[[], bool], timeout: float, what: str = "condition") -> None:
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out after {timeout:.0f} s waiting for {what}")
            time.sleep(0.01)

    # --- services -------------------------------------------------------------------------

    def call_trigger(self, service: str, timeout: float = 10.0) -> Trigger.Response:
        client = self.node.create_client(Trigger, service, qos_profile=service_qos())
        try:
            if not client.wait_for_service(timeout_sec=timeout):
                raise TimeoutError(
                    f"service {service} is not available (is the node running on this domain?)"
                )
            future = client.call_async(Trigger.Request())
            self.wait_for(future.done, timeout, f"the reply of {service}")
            return future.result()
        finally:
            self.node.destroy_client(client)

    def close(self) -> None:
        self._executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()
        rclpy.try_shutdown(context=self.context)
        self._thread.join(timeout=2.0)

    def __enter__(self) -> GraphClient:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
