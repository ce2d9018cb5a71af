"""SIGINT and SIGTERM, the clean stop of every DPA node and `dpa` command, whatever was inherited.

Two ways to take them:

* `take_sigint()` (the `dpa` command): a stop signal raises KeyboardInterrupt at once, in
  the main thread, wherever it is; the command's `finally` blocks clean up.
* `take_sigint(defer=True)` (every node): the first stop signal is only noted
  (`stop_requested()`); the node's spin loop sees it between two callbacks and leaves, so no
  callback is cut off half-way: a recorder never stops between opening a split and writing
  its first message, and no exception is raised inside rclpy's C++ (where pybind11 turns it
  into a RuntimeError, or CPython marks it unhandled and kills the process with SIGINT at
  exit). A second stop signal raises KeyboardInterrupt at once: an impatient Ctrl-C still
  stops a node stuck in a callback.

A node started by `dpa_bringup.node_process.NodeProcess` also stops when the process that
started it is gone (killed by SIGKILL, say, before it could stop its nodes): the start-up
names that process in `PARENT_PID_ENV`, and `stop_requested()` notes a stop once this
process has another parent. Without that, such a node lives on under init, holding its ROS
domain and its bag, until someone kills it (seen: 1 h 48 min after a killed `dpa up`).

Nodes install none of rclpy's signal handlers (see `node_main`), so this is the only
handler, and a node's main thread must wake from its waits now and then to see it
(`POLL_S`).

Until `take_sigint` runs, a process has whatever handling it inherited. `NodeProcess` starts
every node of `dpa` and of the tests with the stop signals blocked, and a blocked signal stays
pending, even one inherited as ignored, until the handler is set. The nodes' console scripts
(`ros2 run`) call it before anything heavy is imported (`node_start`), so only Python's own
start-up comes before it; `python -m dpa_sim.sim_node` from a script's background job (SIGINT
ignored) would lose a SIGINT sent during the node's imports, seconds under load.
"""

from __future__ import annotations

import os
import signal
import sys
import threading

POLL_S = 0.1  # the longest a main thread blocks in an rclpy wait: Ctrl-C is seen within this
PARENT_PID_ENV = "DPA_PARENT_PID"  # set by NodeProcess: the pid whose end stops this node
PARENT_GONE = 0  # noted in place of a signal number when the parent went away


_received: list[int] = []  # the stop signals this process got
_parent: list[int] = []  # the pid of the process that started this one, while it is watched


def _interrupt(signum: int, frame: object) -> None:
    _received.append(signum)
    raise KeyboardInterrupt(signal.Signals(signum).name)


def _note_stop(signum: int, frame: object) -> None:
    if _received:  # the second one: stop now
        _interrupt(signum, frame)
    _received.append(signum)


def stop_requested() -> bool:
    """Whether SIGINT or SIGTERM came, or the watched parent process is gone."""
    if not _received and _parent and os.getppid() != _parent[0]:
        _received.append(PARENT_GONE)
        print(
            f"the process that started this one ({_parent[0]}) is gone: stopping", file=sys.stderr, flush=True
        )
    return bool(_received)


def _watch_parent() -> None:
    """Watch the parent named in PARENT_PID_ENV. The variable is taken out of the
    environment, so a process this one starts does not watch its grandparent."""
    text = os.environ.pop(PARENT_PID_ENV, "")
    if text.isdigit():
        _parent[:] = [int(text)]


def take_sigint(defer: bool = False) -> None:
    """Make SIGINT (and SIGTERM) stop this process: raise KeyboardInterrupt, or with `defer`
    note the first one for the spin loop to see (`stop_requested`) and raise on the second.

    A process inherits how its parent handles SIGINT. A script that starts it in the
    background ignores SIGINT, and a Ray worker (or `NodeProcess`, until here) blocks it.
    Such a process would never see the signal, and would stop only by SIGKILL. Only the
    main thread may set a handler, so this does nothing in any other thread."""
    if threading.current_thread() is not threading.main_thread():
        return
    handler = _note_stop if defer else _interrupt
    if defer:
        _watch_parent()  # the spin loop asks stop_requested() every POLL_S: it sees the end
    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    # After the handlers: a signal that waited while blocked (see dpa_bringup.node_process)
    # comes now, to them.
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGINT, signal.SIGTERM})
