"""detector_node: task-change and flip events from the sim's step stream, never told the task.

    ros2 run dpa_detector detector_node --ros-args --params-file config/detector.yaml
    ros2 topic echo /dpa/task_change
    ros2 topic echo /dpa/flip

Every configured method runs on the same batches; each event's status is named after its
method (DESIGN.md §3), so all of them can be compared on one recorded run. A malformed
batch is logged, counted and skipped; the detectors go on with the next one. Batches that
never reach the node (a node that lags a free-running sim loses some: gaps in the sim's step
ids) are counted as `missed` in the diagnostics and logged. With
`checkpoint_file`, a restarted node goes on from its last checkpoint, or from the one before
it when the last cannot be used (said in one line); when neither can, the node exits with
exit_codes.UNUSABLE_FILE and one line saying why.
"""

from __future__ import annotations

import sys

from rclpy.node import Node
from rclpy.qos import QoSProfile

from dpa_detector.config import DetectorConfig
from dpa_detector.detection_session import DetectionSession, load_checkpoint, save_checkpoint
from dpa_msgs_py import contract
from dpa_msgs_py.batch_codec import decode_step
from dpa_msgs_py.event_codec import encode_events, flip_event, task_change_event
from dpa_msgs_py.params import declare_parameters
from dpa_msgs_py.records import Event, MalformedRecord
from dpa_runtime import float_kernels
from dpa_runtime.node_main import run_node
from dpa_runtime.sigint import stop_requested


class DetectorNode(Node):
    def __init__(self, **node_kwargs) -> None:
        super().__init__(contract.DETECTOR_NODE.name, **node_kwargs)
        cfg = declare_parameters(self, DetectorConfig)
        float_kernels.use_for_node(cfg.float_kernels)  # before the dynamics model's first torch operation
        self.session = self._restored(cfg) or DetectionSession(cfg)
        self._saved_batches = self.session.counters.batches
        # The sim's step topic is latched with depth 1; a deeper queue of our own keeps every
        # batch while the detectors catch up (a lost batch only costs its transitions).
        q = contract.STEP.qos
        step_qos = QoSProfile(
            history=q.history, depth=cfg.step_queue_depth, reliability=q.reliability, durability=q.durability
        )
        self.create_subscription(contract.STEP.msg_type, contract.STEP.name, self._on_step, step_qos)
        self._pub_change = self.create_publisher(
            contract.TASK_CHANGE.msg_type, contract.TASK_CHANGE.name, contract.TASK_CHANGE.qos
        )
        self._pub_flip = self.create_publisher(contract.FLIP.msg_type, contract.FLIP.name, contract.FLIP.qos)
        self._pub_diag = self.create_publisher(
            contract.DIAGNOSTICS.msg_type, contract.DIAGNOSTICS.name, contract.DIAGNOSTICS.qos
        )
        self.create_timer(cfg.diagnostics_period_s, self._publish_diagnostics)
        if cfg.checkpoint_file:
            self.create_timer(cfg.checkpoint_every_s, self._checkpoint)
        self.get_logger().info(
            f"watching {contract.STEP.name} with {cfg.methods} and the flip detector; "
            f"float kernels {float_kernels.describe()}"
        )

    def _restored(self, cfg: DetectorConfig) -> DetectionSession | None:
        """The session of the last checkpoint (or of the one before it, when the last cannot be
        used); None without one. StateFileError (the node stops, saying why) when neither can."""
        if not cfg.checkpoint_file:
            return None
        restored = load_checkpoint(cfg, cfg.checkpoint_file)
        if restored is None:
            return None
        session, c = restored.value, restored.value.counters
        if restored.newest_problem is not None:
            self.get_logger().warning(restored.fallback_line(f"{c.batches} batches, env-step {c.env_steps}"))
        self.get_logger().info(
            f"resumed from {restored.path}: {c.batches} batches, env-step {c.env_steps}, "
            f"tasks {session.tasks()} (restored: {session.resumable_methods()}; the others start afresh)"
        )
        return session

    def _checkpoint(self) -> None:
        if self.session.counters.batches != self._saved_batches:  # nothing new: nothing to write
            save_checkpoint(self.session, self.session.config.checkpoint_file)
            self._saved_batches = self.session.counters.batches

    def destroy_node(self) -> None:
        # A stop signal waits for the callback in progress, so the state is whole: a clean stop
        # loses nothing. After an error, the last timed checkpoint stands.
        if self.session.config.checkpoint_file and stop_requested():
            self._checkpoint()
        super().destroy_node()

    def _on_step(self, msg) -> None:
        missed = self.session.counters.missed
        try:
            batch = decode_step(msg)
            changes, flips = self.session.observe(batch)
        except MalformedRecord as err:
            self.session.counters.malformed += 1
            self.get_logger().error(f"ignored a malformed step batch: {err}", throttle_duration_sec=1.0)
            return
        if self.session.counters.missed > missed:  # lost on the way: the detectors lag the sim
            self.get_logger().warning(
                f"{self.session.counters.missed} step batches missed so far (before step {batch.step_id})",
                throttle_duration_sec=5.0,
            )
        for decision in self.session.pop_decisions():  # the evidence behind each alarm, in the log
            self.get_logger().info(decision.describe())
        stamp = self.get_clock().now().to_msg()
        if changes:
            self._pub_change.publish(
                encode_events([task_change_event(c) for c in changes], contract.DETECTOR_NODE.name, stamp)
            )
            for c in changes:
                self.get_logger().info(task_change_event(c).message)
        if flips:
            self._pub_flip.publish(
                encode_events([flip_event(f) for f in flips], contract.DETECTOR_NODE.name, stamp)
            )

    def _publish_diagnostics(self) -> None:
        c = self.session.counters
        values = {
            "batches": str(c.batches),
            "env_steps": str(c.env_steps),
            "missed": str(c.missed),
            contract.MALFORMED_KEY: str(c.malformed),
            "flips": str(c.flips),
            "recoveries": str(c.recoveries),
            "ms_per_batch": f"{1000 * c.busy_s / max(c.batches, 1):.3f}",
            **{f"changes.{m}": str(c.changes[m]) for m in self.session.config.methods},
            **{f"task.{m}": t for m, t in self.session.tasks().items()},
            **{f"phase.{m}": p for m, p in self.session.phases().items()},
        }
        message = f"{c.batches} batches, {sum(c.changes.values())} task changes, {c.flips} flips"
        self._pub_diag.publish(
            encode_events(
                [Event(contract.DETECTOR_NODE.name, message, values)],
                contract.DETECTOR_NODE.name,
                self.get_clock().now().to_msg(),
            )
        )


def main(args: list[str] | None = None) -> int:
    return run_node("detector_node", DetectorNode, args)


if __name__ == "__main__":
    sys.exit(main())
