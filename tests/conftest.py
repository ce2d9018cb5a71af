"""Fixtures for tests that run real nodes over DDS, each test on its own ROS domain."""

from __future__ import annotations

import itertools
import os

import pytest

from dpa_bringup.graph_client import GraphClient
from dpa_bringup.node_process import DOMAIN_ID_RANGE, NodeProcess, pick_domain_id, ros_args

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"  # never talk beyond this machine
_domains = itertools.count(pick_domain_id())


@pytest.fixture
def domain_id() -> int:
    return DOMAIN_ID_RANGE[next(_domains) % len(DOMAIN_ID_RANGE)]


@pytest.fixture
def start_node(domain_id, tmp_path):
    """start_node(module, params=None, params_file=None) -> a running NodeProcess."""
    procs: list[NodeProcess] = []

    def start(module: str, params: dict | None = None, params_file=None, name: str = "") -> NodeProcess:
        proc = NodeProcess(module, domain_id, ros_args(params, params_file), tmp_path, name)
        procs.append(proc)
        return proc

    yield start
    for proc in procs:
        code = proc.stop()
        if code not in (0, -9, None):
            print(f"--- {proc.name} exited {code}; log tail:\n{proc.log_tail()}")


@pytest.fixture
def client(domain_id):
    with GraphClient("dpa_test_client", domain_id=domain_id) as c:
        yield c
