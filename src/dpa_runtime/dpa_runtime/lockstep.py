"""The lockstep hot path: one subscription and one publisher on a lean node of their own.

rclpy's executor rebuilds its wait set from every entity of its nodes on each wake-up, and
an ordinary node brings six parameter services, its own services and timers. Measured here,
that bookkeeping cost more than the physics of a 16-env batch. So the sim and the learner
each put the step/action traffic on a LockstepEndpoint, spun alone in the main thread, and
everything else (services, parameters, timers) on their main node, spun in a side thread.
Callbacks of the two threads that touch shared state must hold the owner's lock.

The endpoint's executor is rclpy's events executor (its wait and dispatch in C++): less of
each round trip is rclpy's own Python than with the SingleThreadedExecutor (measured:
docs/notes/measurements.md). It runs the same callback, once per message, in this thread.
"""

from __future__ import annotations

import threading
from collections.abc import Callable
from typing import Any

from rclpy.context import Context
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.experimental import EventsExecutor
from rclpy.node import Node
from rclpy.task import Future

from dpa_msgs_py.contract import Topic
from dpa_runtime.sigint import POLL_S, stop_requested


class LockstepEndpoint:
    def __init__(
        self,
        name: str,
        inbound: Topic,
        outbound: Topic,
        on_message: Callable[[Any], None],
        context: Context | None = None,
    ) -> None:
        self.node = Node(name, context=context, start_parameter_services=False)
        self.publisher = self.node.create_publisher(outbound.msg_type, outbound.name, outbound.qos)
        self.node.create_subscription(inbound.msg_type, inbound.name, on_message, inbound.reader_qos)
        self.executor = EventsExecutor(context=self.node.context)
        self.executor.add_node(self.node)

    def destroy(self) -> None:
        self.executor.shutdown(timeout_sec=1.0)
        self.node.destroy_node()


def spin(main: Node, endpoint: LockstepEndpoint, until: Callable[[], bool] | None = None) -> None:
    """Spin `main` in a side thread and the endpoint in this one, until shutdown (or `until()`)."""
    side = SingleThreadedExecutor(context=main.context)
    side.add_node(main)
    # The side thread must have left its wait before its executor is shut down (shutting an
    # executor down destroys what a wait in another thread may still use): it spins until
    # this future is done (or the context is shut down), and is joined first.
    done = Future()

    def spin_side() -> None:
        try:
            side.spin_until_future_complete(done)
        except ExternalShutdownException:
            pass

    thread = threading.Thread(target=spin_side, name=f"{main.get_name()}-side", daemon=True)
    thread.start()
    try:
        # short waits: this thread must see Ctrl-C (see node_main), also when the peer is silent
        while main.context.ok() and not stop_requested() and (until is None or not until()):
            endpoint.executor.spin_once(timeout_sec=POLL_S)
    finally:
        if not done.done():
            done.set_result(None)  # wakes the side executor
        thread.join(timeout=5.0)
        side.shutdown(timeout_sec=1.0)
