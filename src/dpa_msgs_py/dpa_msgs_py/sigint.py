"""SIGINT, the clean stop of every DPA node and of the `dpa` commands, whatever was inherited."""

from __future__ import annotations

import signal
import threading


def take_sigint() -> None:
    """Make SIGINT raise KeyboardInterrupt again.

    A process inherits how its parent handles SIGINT. A script that starts it in the
    background ignores SIGINT, and a Ray worker blocks it. Such a process never sees the
    signal, so it stops only by SIGKILL. Only the main thread may set a handler, so this
    does nothing in any other thread."""
    if threading.current_thread() is not threading.main_thread():
        return
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT})
    signal.signal(signal.SIGINT, signal.default_int_handler)
