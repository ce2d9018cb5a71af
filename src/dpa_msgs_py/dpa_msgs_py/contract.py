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
| /dpa/policy                 | std_msgs/UInt8MultiArray       | reliable, transient local |
| /dpa/eval                   | diagnostic_msgs/DiagnosticArray| reliable, depth 100       |
| /dpa/camera/image/compressed| sensor_msgs/CompressedImage    | best effort, depth 2      |
| /dpa_sim/set_task/<task>    | std_srvs/Trigger (service)     |                           |
| /dpa_sim/reset              | std_srvs/Trigger (service)     |                           |
| /dpa_learner/anchors/list   | std_srvs/Trigger (service)     | reply: JSON list          |
| /dpa_learner/anchors/save   | std_srvs/Trigger (service)     | save policy as candidate  |
| /dpa_learner/anchors/unpin  | std_srvs/Trigger (service)     | pin: param anchor_pin     |

/dpa/step and /dpa/action are tables (see `batch_codec`): one row per env, column names in
the layout. The sim publishes a StepBatch, the learner answers with the ActionBatch for the
same step id, the sim steps all envs once and publishes the next StepBatch (lockstep).

This module is also the one place for the nodes' names and the files a run writes. It is
plain data: importing it imports neither rclpy nor a message package (the ROS-free cores and
the offline analysis use it); a Topic's message class and QoS profile are made on first use.
"""

from __future__ import annotations

import importlib
import re
from dataclasses import dataclass
from typing import Any


@dataclass(frozen=True)
class Topic:
    name: str
    type_name: str  # the ROS type name, as rosbag2 and `ros2 topic info` write it
    depth: int
    latched: bool  # transient local: a late subscriber still gets the last message
    description: str
    best_effort: bool = False  # a stream where a late message is worth less than none (video)
    # What a reader keeps (at least `depth`): room for messages of other publishers, so that a
    # stray or malformed one never pushes out the one a node waits for (lockstep would stall).
    read_depth: int = 0

    @property
    def msg_type(self) -> type:
        """The message class (imports its message package)."""
        package, _, message = self.type_name.split("/")
        return getattr(importlib.import_module(f"{package}.msg"), message)

    @property
    def qos(self) -> Any:
        """The rclpy QoSProfile: reliable (or best effort), keep last `depth`, transient local if latched."""
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

        return QoSProfile(
            history=HistoryPolicy.KEEP_LAST,
            depth=self.depth,
            reliability=ReliabilityPolicy.BEST_EFFORT if self.best_effort else ReliabilityPolicy.RELIABLE,
            durability=DurabilityPolicy.TRANSIENT_LOCAL if self.latched else DurabilityPolicy.VOLATILE,
        )

    @property
    def reader_qos(self) -> Any:
        """The QoS a DPA node subscribes with: `qos`, keeping `read_depth` messages."""
        qos = self.qos
        qos.depth = max(self.depth, self.read_depth)
        return qos


TABLE_TYPE = "std_msgs/msg/Float64MultiArray"
BYTES_TYPE = "std_msgs/msg/UInt8MultiArray"
STRING_TYPE = "std_msgs/msg/String"
DIAGNOSTICS_TYPE = "diagnostic_msgs/msg/DiagnosticArray"

# Lockstep keeps one batch in flight. The step topic is latched so that a learner that
# starts after the sim still receives the batch the sim is waiting on.
STEP = Topic(
    "/dpa/step",
    TABLE_TYPE,
    1,
    True,
    "per-step batch from the sim: one row per env (see batch_codec)",
    read_depth=100,
)
ACTION = Topic(
    "/dpa/action",
    TABLE_TYPE,
    1,
    False,
    "action batch from the learner, answering the step id it repeats",
    read_depth=100,
)
TASK = Topic("/dpa/task", STRING_TYPE, 1, True, "the sim's current (ground-truth) task name")
EPISODE = Topic(
    "/dpa/episode",
    DIAGNOSTICS_TYPE,
    100,
    False,
    "one status per finished episode: return, length, task, flips",
)
TASK_CHANGE = Topic(
    "/dpa/task_change", DIAGNOSTICS_TYPE, 100, False, "detected task changes, one status per event"
)
FLIP = Topic("/dpa/flip", DIAGNOSTICS_TYPE, 100, False, "flip and recovery events")
DIAGNOSTICS = Topic("/diagnostics", DIAGNOSTICS_TYPE, 10, False, "node health: counters, rates, current task")
LEARNER_STATS = Topic(
    "/dpa/learner/stats",
    DIAGNOSTICS_TYPE,
    100,
    False,
    "one status per PPO update (UpdateStats): returns, losses, KL to the anchor, lambda",
)
# The learner's policy every `eval_every` env-steps, as safetensors bytes (see policy_codec).
# Latched with a few kept, so an evaluator that starts late, or is busy, misses none of them.
POLICY = Topic(
    "/dpa/policy",
    BYTES_TYPE,
    4,
    True,
    "the learner's policy for evaluation (safetensors bytes)",
    read_depth=32,
)
EVAL = Topic(
    "/dpa/eval", DIAGNOSTICS_TYPE, 100, False, "one status per evaluated task of a policy (EvalResult)"
)
# Env 0 seen by the sim's tracking camera at the sim's camera_hz (JPEG; off by default).
CAMERA = Topic(
    "/dpa/camera/image/compressed",
    "sensor_msgs/msg/CompressedImage",
    2,
    False,
    "env 0 through a camera that follows its torso (JPEG), at the sim's camera_hz",
    best_effort=True,
)
TOPICS = {
    t.name: t
    for t in (
        STEP,
        ACTION,
        TASK,
        EPISODE,
        TASK_CHANGE,
        FLIP,
        DIAGNOSTICS,
        LEARNER_STATS,
        POLICY,
        EVAL,
        CAMERA,
    )
}


# --- nodes ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class NodeInfo:
    name: str  # the ROS node name, also the node's section in a parameter file
    package: str
    executable: str  # `ros2 run <package> <executable>`

    @property
    def module(self) -> str:
        """The Python module whose main() runs the node (`python -m <module>`)."""
        return f"{self.package}.{self.executable}"


SIM_NODE = NodeInfo("dpa_sim", "dpa_sim", "sim_node")
LEARNER_NODE = NodeInfo("dpa_learner", "dpa_learner", "learner_node")
DETECTOR_NODE = NodeInfo("dpa_detector", "dpa_detector", "detector_node")
RECORDER_NODE = NodeInfo("dpa_recorder", "dpa_recorder", "recorder_node")
EVALUATOR_NODE = NodeInfo("dpa_evaluator", "dpa_evaluator", "evaluator_node")

# Who reads what: every topic each node subscribes to (its lockstep endpoint's too; the
# learner reads TASK_CHANGE with task_source: detector). Each node checks what it reads,
# refuses what breaks the contract and counts it (`malformed` on /diagnostics);
# tests/test_fuzz_nodes.py sends malformed messages on every topic here to its readers and
# checks each node's subscriptions in the graph against this list, so a subscription added
# to a node and not here fails there. The recorder is not here: it decodes nothing, it
# writes the bytes of whatever its `topics` parameter names.
READERS: dict[str, tuple[Topic, ...]] = {
    SIM_NODE.name: (ACTION,),
    LEARNER_NODE.name: (STEP, EVAL, TASK_CHANGE),
    EVALUATOR_NODE.name: (POLICY,),
    DETECTOR_NODE.name: (STEP,),
}
EVENTS_COMMAND_READS = (TASK_CHANGE, FLIP)  # `dpa events` prints every status of these
MALFORMED_KEY = "malformed"  # in every node's /diagnostics status: the messages it refused

SIM_RESET_SERVICE = f"/{SIM_NODE.name}/reset"
# The anchor store (std_srvs/Trigger; the reply's message is one line of JSON or a summary).
ANCHORS_LIST_SERVICE = f"/{LEARNER_NODE.name}/anchors/list"
ANCHORS_SAVE_SERVICE = f"/{LEARNER_NODE.name}/anchors/save"
ANCHORS_UNPIN_SERVICE = f"/{LEARNER_NODE.name}/anchors/unpin"
ANCHOR_PIN_PARAMETER = "anchor_pin"  # `ros2 param set /dpa_learner anchor_pin <id>` pins an anchor


def service_type() -> type:
    """std_srvs/srv/Trigger, the type of every DPA service (imports std_srvs)."""
    from std_srvs.srv import Trigger

    return Trigger


# rclpy's default service QoS keeps the last 10 requests: a burst of calls beyond that
# overwrites queued requests, and their callers wait for a reply that never comes (3 clients
# x 50 calls got 32 answers). A deep queue keeps every request until the node takes it.
SERVICE_QUEUE_DEPTH = 1000


def service_qos() -> Any:
    """The QoSProfile of every DPA service server: reliable, volatile, SERVICE_QUEUE_DEPTH deep."""
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=SERVICE_QUEUE_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE,
    )


# --- experiment files: the sections beside the nodes' ----------------------------------------
UP_SECTION = "dpa_up"  # `dpa up`: which nodes run, restarts, the run's time limit
SWEEP_SECTION = "dpa_sweep"  # `dpa sweep`: seeds, lambdas, variants, references, baseline

# --- files: what a run folder holds ----------------------------------------------------------
PARAMS_FILE = "params.yaml"  # every node's ROS parameters for one run
METRICS_FILE = "metrics.jsonl"  # the learner: one JSON object (UpdateStats) per PPO update
CHECKPOINT_FILE = "checkpoint.pt"  # the learner: everything needed to go on after a crash
RUN_CHECKPOINT_FILE = "run_checkpoint.pt"  # `dpa train`: sim, learner and anchors, for --resume
EVAL_FILE = "eval.jsonl"  # `dpa train`: one JSON object (EvalResult) per evaluated task and policy
TASK_CHANGES_FILE = "task_changes.jsonl"  # `dpa train` following a detector: one TaskChange a line
ALARMS_FILE = "alarms.jsonl"  # `dpa train` following the dynamics detector: one AlarmDecision a line
CONFIG_FILE = "config.json"  # `dpa train`: the run's flat sim and learner configs, written at its start
POLICY_FILE = "policy.safetensors"  # a finished run's final policy (weights only): `dpa watch`, the archive
RUN_FILE = "run.json"  # `dpa train`: the run's state (running / finished), its commit and env-steps
RECHECKS_FILE = "rechecks.jsonl"  # an archived cell's: one Recheck a line, appended by `dpa recheck`
# an archived cell's: the morphology file its sim read (config.json names where it was then)
MORPHOLOGY_COPY_FILE = "morphologies.yaml"
RECHECK_STEPS = 204_800  # `dpa recheck`'s default rerun: 2 evaluations of every task in A-E2, a minute
RUN_RUNNING, RUN_FINISHED = "running", "finished"  # the states RUN_FILE names
# The learner's float_kernels (dpa_runtime.float_kernels); the report reads them from config.json.
FLOAT_KERNELS_NATIVE, FLOAT_KERNELS_PORTABLE = "native", "portable"
UP_LEARNER_DIR = "learner"  # `dpa up`: the learner's folder in the run's (metrics.jsonl, anchors)
TENSORBOARD_DIR = "tensorboard"  # TensorBoard event files (`tensorboard --logdir runs`)
SPLIT_PREFIX = "split_"  # the recorder: OUT/split_0000/, split_0001/, ... one bag each
BAG_METADATA_FILE = "metadata.yaml"  # rosbag2's file in every complete bag folder

_TASK_NAME = re.compile(r"[a-z][a-z0-9_]*")
MAX_TASK_NAME = 64  # an anchor's file name is its task's and a number: far below 255 bytes


def check_task_name(task: str) -> str:
    """Task names become service and file names, so they must be ROS name tokens."""
    if not _TASK_NAME.fullmatch(task) or len(task) > MAX_TASK_NAME:
        raise ValueError(
            f"task name {task[:80]!r} is not valid: use at most {MAX_TASK_NAME} lower-case letters, "
            "digits and '_', starting with a letter"
        )
    return task


def set_task_service(task: str) -> str:
    return f"/{SIM_NODE.name}/set_task/{check_task_name(task)}"
