"""The `main()` of every DPA node: init, build, spin until Ctrl-C or shutdown, clean up.

A bad configuration exits 1 with the reason and no traceback; an error raised later (in a
callback) is a bug and keeps its traceback. A node with a `lockstep` endpoint gets its hot
path spun in this thread and everything else in a side thread (see `lockstep`).
"""

from __future__ import annotations

import faulthandler
import sys
from collections.abc import Callable
from typing import Any

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node

from dpa_msgs_py.lockstep import spin
from dpa_msgs_py.params import ConfigError
from dpa_msgs_py.sigint import take_sigint


def _spin_plain(node: Node, until: Callable[[], bool] | None) -> None:
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        if until is None:
            executor.spin()
        while node.context.ok() and until is not None and not until():
            executor.spin_once(timeout_sec=0.1)
    finally:
        executor.shutdown(timeout_sec=1.0)  # before the node is destroyed


def run_node(
    program: str,
    make_node: Callable[[], Node],
    args: list[str] | None = None,
    until: Callable[[Any], bool] | None = None,
) -> int:
    """Run the node `make_node()` builds until Ctrl-C, shutdown or `until(node)`; returns the exit code."""
    # A crash in native code (rclpy, MuJoCo, torch) prints every thread's Python stack to the log.
    faulthandler.enable()
    take_sigint()
    rclpy.init(args=args)
    node = None
    try:
        try:
            node = make_node()
        except (ConfigError, ValueError) as err:
            print(f"{program}: configuration error: {err}", file=sys.stderr)
            return 1
        stop = None if until is None else (lambda: until(node))
        if getattr(node, "lockstep", None) is not None:
            spin(node, node.lockstep, until=stop)
        else:
            _spin_plain(node, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except RuntimeError:
        # rclpy 7.1: a subscription's take that races with the SIGINT shutdown of the context
        # raises "Unable to convert call argument '0' to Python object" from take_message.
        # The node is stopping anyway; anything raised while the context is still up is a bug.
        if node is None or node.context.ok():
            raise
    finally:
        if node is not None:
            node.destroy_node()  # a lockstep node destroys its endpoint too
        rclpy.try_shutdown()
    return 0
