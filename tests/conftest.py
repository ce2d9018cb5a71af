"""Fixtures for tests that run real nodes over DDS, each test on its own ROS domain."""

from __future__ import annotations

import itertools
import os
import signal
import subprocess
import sys

import pytest

from dpa_bringup.graph_client import GraphClient
from dpa_bringup.node_process import NodeProcess, isolated_env, pick_domain_id, ros_args, usable_domain_ids

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # never talk beyond this machine
# DPA_DOMAIN_IDS=FIRST-LAST keeps the tests off other domains (and each pytest-xdist worker
# off the others': the root conftest.py gives each its share)
_ids = usable_domain_ids()
_domains = itertools.count(pick_domain_id())


@pytest.fixture
def domain_id() -> int:
    return _ids[next(_domains) % len(_ids)]


# Exit codes a node may end a test with: a clean exit (0) or the SIGKILL a test sent it.
CLEAN_OR_KILLED = (0, -signal.SIGKILL)
STOP_TIMEOUT_S = 20.0  # from SIGINT to exit: a clean stop takes a second or two on a busy machine


@pytest.fixture
def start_node(domain_id, tmp_path):
    """start_node(module, params=None, params_file=None) -> a running NodeProcess.

    At the end of the test every node is stopped (SIGINT). A node that exited with an error
    (an exception, a crash, a bad configuration), or that was still running STOP_TIMEOUT_S
    after the SIGINT and had to be killed, fails the test with its last log lines."""
    procs: list[NodeProcess] = []

    def start(module: str, params: dict | None = None, params_file=None, name: str = "") -> NodeProcess:
        proc = NodeProcess(module, domain_id, ros_args(params, params_file), tmp_path, name)
        procs.append(proc)
        return proc

    yield start
    failed = []
    for proc in procs:
        code = proc.stop(STOP_TIMEOUT_S)
        if proc.killed_on_stop:
            failed.append(
                f"{proc.name} ignored SIGINT or hung in its shutdown: still running "
                f"{STOP_TIMEOUT_S:.0f} s after it, it was killed; its last log lines:\n{proc.log_tail()}"
            )
        elif code not in CLEAN_OR_KILLED:
            failed.append(f"{proc.name} exited with code {code}; its last log lines:\n{proc.log_tail()}")
    if failed:
        pytest.fail("\n".join(failed), pytrace=False)


@pytest.fixture
def client(domain_id):
    with GraphClient("dpa_test_client", domain_id=domain_id) as c:
        yield c


@pytest.fixture
def refuses_configuration(domain_id):
    """refuses_configuration(module, ros_args, reason): the node exits 1 at start, saying why in
    one line."""

    def check(module: str, args: list[str], reason: str) -> None:
        proc = subprocess.run(
            [sys.executable, "-m", module, "--ros-args", *args],
            env=isolated_env(domain_id),
            capture_output=True,
            text=True,
            timeout=60,
        )
        assert proc.returncode == 1, proc.stderr
        assert (
            "configuration error" in proc.stderr and reason in proc.stderr and "Traceback" not in proc.stderr
        )
        assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr

    return check
