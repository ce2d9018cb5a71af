"""The `main()` of every DPA node: init, build, spin until Ctrl-C or shutdown, clean up.

A bad configuration (also a file or folder it names that cannot be read or made) exits 1
with the reason and no traceback. Two failures that a restart cannot help end with one line
and an exit code of `exit_codes` that a supervisor does not restart: a file the node goes on
from that it cannot use (`state_file.StateFileError`, at its start or at its first batch:
`UNUSABLE_FILE`), and a file it cannot write for want of space (a full disk, a file-size
limit, a quota: `CANNOT_WRITE`). Any other error raised later (in a
callback) is a bug and keeps its traceback. A node with a `lockstep` endpoint gets its hot
path spun in this thread and everything else in a side thread (see `lockstep`).

Why no rclpy signal handlers (`SignalHandlerOptions.NO`): rclpy's SIGINT/SIGTERM handler
wakes a helper thread that triggers every executor's SIGINT guard condition from a global
list, without a lock. At the same moment Python raises KeyboardInterrupt here and the
teardown shuts the executors down, which unregisters and destroys those guard conditions:
the helper thread then triggers freed memory and the node dies of SIGSEGV at exit (seen in
1 of ~10 stops under load; core dumps show the fault in rcl_trigger_guard_condition called
from that thread, rclpy 7.x as in Jazzy). Without rclpy's handlers the helper thread never
runs: `take_sigint(defer=True)` notes a stop signal, and the spin loop, whose waits are at
most `POLL_S` long, leaves between two callbacks when it sees it.
"""

from __future__ import annotations

import faulthandler
import logging
import os
import sys
from collections.abc import Callable
from typing import Any, NoReturn

import rclpy
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.signals import SignalHandlerOptions

from dpa_msgs_py.params import ConfigError
from dpa_runtime.exit_codes import CANNOT_WRITE, NO_SPACE_ERRNOS, UNUSABLE_FILE
from dpa_runtime.lockstep import spin
from dpa_runtime.sigint import POLL_S, stop_requested, take_sigint
from dpa_runtime.state_file import RESTORE_OR_START_AFRESH, StateFileError


def _spin_plain(node: Node, until: Callable[[], bool] | None) -> None:
    executor = SingleThreadedExecutor(context=node.context)
    executor.add_node(node)
    try:
        while node.context.ok() and not stop_requested() and (until is None or not until()):
            executor.spin_once(timeout_sec=POLL_S)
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
    take_sigint(defer=True)
    rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
    node = None
    try:
        try:
            node = make_node()
        except StateFileError:
            raise
        except (ConfigError, ValueError, OSError) as err:  # OSError: a file or folder it names
            if isinstance(err, OSError) and err.errno in NO_SPACE_ERRNOS:
                raise  # no room: not the configuration's fault
            print(f"{program}: configuration error: {err}", file=sys.stderr)
            return 1
        stop = None if until is None else (lambda: until(node))
        if getattr(node, "lockstep", None) is not None:
            spin(node, node.lockstep, until=stop)
        else:
            _spin_plain(node, stop)
    except StateFileError as err:
        print(f"{program}: {err}: {RESTORE_OR_START_AFRESH}", file=sys.stderr, flush=True)
        return UNUSABLE_FILE
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except OSError as err:
        if err.errno not in NO_SPACE_ERRNOS:
            raise
        where = err.filename or "its output"
        print(
            f"{program}: cannot write {where}: {err.strerror}; what was written before is kept: "
            "make room (or raise the file-size limit), then resume the run",
            file=sys.stderr,
        )
        return CANNOT_WRITE
    except RuntimeError:
        # The KeyboardInterrupt of a second stop signal that comes while rclpy's pybind11
        # code converts a call's arguments (e.g. take_message) surfaces as "Unable to convert
        # call argument '0' to Python object". The node is stopping anyway; anything raised
        # without a stop signal (or shutdown) is a bug.
        if not stop_requested() and (node is None or node.context.ok()):
            raise
    finally:
        if node is not None:
            node.destroy_node()  # a lockstep node destroys its endpoint too
        rclpy.try_shutdown()
    if stop_requested():
        _exit_after_stop()
    return 0


def _exit_after_stop() -> NoReturn:
    """Leave the process with exit 0 after a stop signal, the node torn down, without the
    interpreter's own teardown. Two reasons. A second (impatient) signal that lands while
    rclpy's C++ runs Python code (it calls PyRun_String) sets CPython's flag for an unhandled
    KeyboardInterrupt, even though we handle it: the interpreter then ends by killing itself
    with SIGINT (exit -2, no traceback; 3 of 14 learners stopped right after their sim, when
    the first signal raised too). And finalising torch & co. takes seconds under load (the
    evaluator, at its nice 10: up to 35 s). Everything of ours is closed by now; the DDS
    participant goes with the context, the console buffers last."""
    rclpy.get_default_context().destroy()
    logging.shutdown()
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)
