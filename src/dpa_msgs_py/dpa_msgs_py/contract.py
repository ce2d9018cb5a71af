"""Every topic and service of DPA-ROS: its name, its standard type, its QoS, its layout.

Standard interfaces only, so `ros2 topic echo`, `ros2 service call`, rosbag2, PlotJuggler and
Foxglove understand everything without a custom message package.

| name                        | type                           | QoS                       |
|-----------------------------|--------------------------------|---------------------------|
| /dpa/step                   | std_msgs/Float64MultiArray     | reliable, transient local |
| /dpa/action                 | std_msgs/Float64MultiArray     | reliable, volatile        |
| /dpa/task                   | std_msgs/String                | reliable, transient local |
| /dpa/episode                | diagnostic_msgs/DiagnosticArray| reliable, depth 100       |
| /dpa/task_change            | diagnostic_msgs/DiagnosticArray| reliable, depth 100       |
| /dpa/flip                   | diagnostic_msgs/DiagnosticArray| reliable, depth 100       |
| /diagnostics                | diagnostic_msgs/DiagnosticArray| reliable, depth 10        |
| /dpa/learner/stats          | diagnostic_msgs/DiagnosticArray| reliable, depth 100       |
| /dpa_sim/set_task/<task>    | std_srvs/Trigger (service)     |                           |
| /dpa_sim/reset              | std_srvs/Trigger (service)     |                           |
| /dpa_learner/anchors/list   | std_srvs/Trigger (service)     | reply: JSON list          |
| /dpa_learner/anchors/save   | std_srvs/Trigger (service)     | save policy as candidate  |
| /dpa_learner/anchors/unpin  | std_srvs/Trigger (service)     | pin: param anchor_pin     |

/dpa/step and /dpa/action are tables (see `batch_codec`): one row per env, column names in
the layout. The sim publishes a StepBatch, the learner answers with the ActionBatch for the
same step id, the sim steps all envs once and publishes the next StepBatch (lockstep).
"""

from __future__ import annotations

import re
from dataclasses import dataclass

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from std_msgs.msg import Float64MultiArray, String
from std_srvs.srv import Trigger


@dataclass(frozen=True)
class Topic:
    name: str
    msg_type: type
    qos: QoSProfile
    description: str


def _qos(depth: int, latched: bool = False) -> QoSProfile:
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


# Lockstep keeps one batch in flight. The step topic is latched so that a learner that
# starts after the sim still receives the batch the sim is waiting on.
STEP = Topic("/dpa/step", Float64MultiArray, _qos(1, latched=True),
             "per-step batch from the sim: one row per env (see batch_codec)")
ACTION = Topic("/dpa/action", Float64MultiArray, _qos(1),
               "action batch from the learner, answering the step id it repeats")
TASK = Topic("/dpa/task", String, _qos(1, latched=True),
             "the sim's current (ground-truth) task name")
EPISODE = Topic("/dpa/episode", DiagnosticArray, _qos(100),
                "one status per finished episode: return, length, task, flips")
TASK_CHANGE = Topic("/dpa/task_change", DiagnosticArray, _qos(100),
                    "detected task changes, one status per event")
FLIP = Topic("/dpa/flip", DiagnosticArray, _qos(100), "flip and recovery events")
DIAGNOSTICS = Topic("/diagnostics", DiagnosticArray, _qos(10),
                    "node health: counters, rates, current task")
LEARNER_STATS = Topic("/dpa/learner/stats", DiagnosticArray, _qos(100),
                      "one status per PPO update: returns, losses, KL to the anchor, lambda, env-steps/s")

SIM_NODE_NAME = "dpa_sim"
SIM_RESET_SERVICE = f"/{SIM_NODE_NAME}/reset"
LEARNER_NODE_NAME = "dpa_learner"
# The anchor store (std_srvs/Trigger; the reply's message is one line of JSON or a summary).
ANCHORS_LIST_SERVICE = f"/{LEARNER_NODE_NAME}/anchors/list"
ANCHORS_SAVE_SERVICE = f"/{LEARNER_NODE_NAME}/anchors/save"
ANCHORS_UNPIN_SERVICE = f"/{LEARNER_NODE_NAME}/anchors/unpin"
ANCHOR_PIN_PARAMETER = "anchor_pin"  # `ros2 param set /dpa_learner anchor_pin <id>` pins an anchor
SERVICE_TYPE = Trigger

_TASK_NAME = re.compile(r"^[a-z][a-z0-9_]*$")


def check_task_name(task: str) -> str:
    """Task names become service names, so they must be ROS name tokens."""
    if not _TASK_NAME.match(task):
        raise ValueError(
            f"task name {task!r} is not valid: use lower-case letters, digits and '_', "
            "starting with a letter"
        )
    return task


def set_task_service(task: str) -> str:
    return f"/{SIM_NODE_NAME}/set_task/{check_task_name(task)}"
