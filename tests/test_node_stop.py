"""Ctrl-C (SIGINT) and SIGTERM stop a node cleanly, exit 0, even while nothing arrives.

The nodes install none of rclpy's signal handlers (see dpa_msgs_py.node_main): the signal
is only noted, and the main thread must wake from its waits to see the note. A
learner with no sim is the hardest case: its lockstep wait would never end on its own."""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

LEARNER = "dpa_learner.learner_node"


def wait_for_log(node, text: str, timeout_s: float = 60.0) -> None:
    deadline = time.monotonic() + timeout_s
    while text not in node.log_tail(50):
        assert node.alive() and time.monotonic() < deadline, f"no {text!r}; log:\n{node.log_tail()}"
        time.sleep(0.1)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_a_learner_waiting_for_a_sim_that_never_comes_stops_on_the_signal(start_node, tmp_path, signum):
    learner = start_node(LEARNER, {"out_dir": str(tmp_path / "learner")})
    wait_for_log(learner, "waiting for")
    time.sleep(0.5)  # deep in its wait now
    learner.proc.send_signal(signum)
    assert learner.proc.wait(15) == 0, learner.log_tail()


def test_a_stop_during_the_imports_waits_for_the_node_and_is_clean(start_node, tmp_path):
    """NodeProcess starts a node with the stop signals blocked until its handler is set."""
    learner = start_node(LEARNER, {"out_dir": str(tmp_path / "learner")})
    time.sleep(0.3)  # torch is still being imported
    learner.proc.send_signal(signal.SIGINT)
    assert learner.proc.wait(60) == 0, learner.log_tail()
    assert "Traceback" not in learner.log_tail(100)


def test_a_deferred_stop_is_noted_first_and_raises_on_the_second_signal(tmp_path):
    """take_sigint(defer=True): the first signal lets the code run on; the second raises."""
    script = (
        "import os, signal\n"
        "from dpa_msgs_py.sigint import stop_requested, take_sigint\n"
        "take_sigint(defer=True)\n"
        "os.kill(os.getpid(), signal.SIGTERM)\n"
        "print('noted', stop_requested(), flush=True)\n"
        "try:\n"
        "    os.kill(os.getpid(), signal.SIGINT)\n"
        "    print('not raised')\n"
        "except KeyboardInterrupt as stop:\n"
        "    print('raised', stop)\n"
    )
    out = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split("\n")[:2] == ["noted True", "raised SIGINT"]
