"""A node started on its own (`ros2 run`) runs the float kernels its parameter names; left
empty, the ones its environment sets, as `dpa up` and `dpa train --ros` set the learner's for
every node. What a node logs is read from torch and MKL in that process."""

from __future__ import annotations

import time

import pytest
import torch

from dpa_msgs_py import contract
from dpa_runtime import float_kernels

EVALUATOR = contract.EVALUATOR_NODE.module
DETECTOR = contract.DETECTOR_NODE.module
EVALUATOR_PARAMS = {"eval_episodes": 1, "max_episode_steps": 20, "tasks": ["vanilla"]}
PORTABLE_LINE = "float kernels DEFAULT, MKL compatible"
WAIT = 60


def kernels_line(node) -> str:
    """The node's start-up line that names its float kernels."""
    deadline = time.monotonic() + WAIT
    while True:
        lines = [line for line in node.log_tail(50).splitlines() if "float kernels" in line]
        if lines:
            return lines[0]
        assert node.alive() and time.monotonic() < deadline, node.log_tail()
        time.sleep(0.1)


def test_an_evaluator_runs_the_kernels_it_is_given_or_else_its_environments(start_node, monkeypatch):
    native = torch.backends.cpu.get_cpu_capability()  # this test process runs the native ones
    assert native != "DEFAULT" or not float_kernels.mkl_compatible()  # else no case could fail
    for name, value in float_kernels.SETTINGS.items():
        monkeypatch.setenv(name, value)  # as dpa up sets them for a portable run
    from_environment = start_node(EVALUATOR, EVALUATOR_PARAMS, name="from_environment")
    asked_native = start_node(EVALUATOR, {**EVALUATOR_PARAMS, "float_kernels": "native"}, name="native")
    for name in float_kernels.SETTINGS:
        monkeypatch.delenv(name)
    asked_portable = start_node(EVALUATOR, {**EVALUATOR_PARAMS, "float_kernels": "portable"}, name="portable")
    assert kernels_line(from_environment).endswith(PORTABLE_LINE)
    assert kernels_line(asked_portable).endswith(PORTABLE_LINE)
    assert kernels_line(asked_native).endswith(f"float kernels {native}")


def test_a_detector_runs_the_kernels_it_is_given(start_node):
    detector = start_node(DETECTOR, {"methods": ["dynamics"], "float_kernels": "portable"})
    assert kernels_line(detector).endswith(PORTABLE_LINE)


@pytest.mark.parametrize("module", [EVALUATOR, DETECTOR])
def test_unknown_float_kernels_are_refused_at_start(refuses_configuration, module):
    refuses_configuration(module, ["-p", "float_kernels:=fastest"], "float_kernels must be one of")
