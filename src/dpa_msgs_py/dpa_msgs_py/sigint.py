"""SIGINT and SIGTERM, the clean stop of every DPA node and `dpa` command, whatever was inherited.

Both raise KeyboardInterrupt in the main thread, which then tears everything down itself.
Nodes install none of rclpy's signal handlers (see `node_main`), so this is the only
handler, and a node's main thread must wake from its waits now and then to see it
(`POLL_S`).
"""

from __future__ import annotations

import signal
import threading

POLL_S = 0.1  # the longest a main thread blocks in an rclpy wait: Ctrl-C is seen within this


_received: list[int] = []  # the stop signals this process got


def _interrupt(signum: int, frame: object) -> None:
    _received.append(signum)
    raise KeyboardInterrupt(signal.Signals(signum).name)


def stop_requested() -> bool:
    """Whether SIGINT or SIGTERM came. The KeyboardInterrupt it raised may have been lost:
    raised while pybind11 (rclpy) converts a call's arguments, it surfaces as a RuntimeError
    ("Unable to convert call argument")."""
    return bool(_received)


def take_sigint() -> None:
    """Make SIGINT (and SIGTERM) raise KeyboardInterrupt.

    A process inherits how its parent handles SIGINT. A script that starts it in the
    background ignores SIGINT, and a Ray worker blocks it. Such a process never sees the
    signal, so it stops only by SIGKILL. Only the main thread may set a handler, so this
    does nothing in any other thread."""
    if threading.current_thread() is not threading.main_thread():
        return
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
    signal.signal(signal.SIGINT, _interrupt)
    signal.signal(signal.SIGTERM, _interrupt)
