"""The nodes' console scripts (`ros2 run dpa_sim sim_node`, ...): each takes the stop signals
before it imports anything heavy.

A node's own module imports MuJoCo, torch, rclpy and its package (seconds under load). A
SIGINT in that time would raise KeyboardInterrupt inside some import (a traceback, not a
clean stop) or, where the node was started with SIGINT ignored (a script's background job),
be lost: the node would run on. Started from here, the process notes a stop signal from its
first moments (`sigint.take_sigint(defer=True)`), and the node's spin loop acts on it as soon
as it runs. This package is the bottom layer, so the node modules are named, not imported.
"""

from __future__ import annotations

import importlib

from dpa_runtime.sigint import take_sigint

NODE_MODULES = {
    "sim_node": "dpa_sim.sim_node",
    "learner_node": "dpa_learner.learner_node",
    "evaluator_node": "dpa_evaluator.evaluator_node",
    "detector_node": "dpa_detector.detector_node",
    "recorder_node": "dpa_recorder.recorder_node",
}


def _start(node: str) -> int:
    take_sigint(defer=True)
    return importlib.import_module(NODE_MODULES[node]).main()


def sim_node() -> int:
    return _start("sim_node")


def learner_node() -> int:
    return _start("learner_node")


def evaluator_node() -> int:
    return _start("evaluator_node")


def detector_node() -> int:
    return _start("detector_node")


def recorder_node() -> int:
    return _start("recorder_node")
