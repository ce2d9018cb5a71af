"""Ctrl-C (SIGINT) and SIGTERM stop a node cleanly, exit 0, even while nothing arrives.

The nodes install none of rclpy's signal handlers (see dpa_msgs_py.node_main): the signal
raises KeyboardInterrupt in the main thread, which must wake from its waits to see it. A
learner with no sim is the hardest case: its lockstep wait would never end on its own."""

from __future__ import annotations

import signal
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
