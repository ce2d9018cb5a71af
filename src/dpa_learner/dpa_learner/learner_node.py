"""learner_node: PPO with the DPA anchor penalty, in lockstep with sim_node.

    ros2 run dpa_learner learner_node --ros-args --params-file config/learner.yaml -p out_dir:=runs/a
    ros2 service call /dpa_learner/anchors/list std_srvs/srv/Trigger
    ros2 param set /dpa_learner anchor_pin vanilla-0003

Every step batch on /dpa/step is answered on /dpa/action; each PPO update goes to
OUT_DIR/metrics.jsonl and to /dpa/learner/stats. The node exits when the run is complete.
Task changes come from the sim's ground truth in each batch (task_source:=oracle, the
paper's setting) or from the detector's /dpa/task_change events of `detector_method`
(task_source:=detector, unsupervised: the learner is never told the task).
After every update it checkpoints to OUT_DIR/checkpoint.pt (the one before kept as
checkpoint.prev.pt); started again on the same OUT_DIR (after a crash or a SIGKILL) it goes on
from there, with its anchor store, or from the one before when the last cannot be used. When
neither can, the node exits with exit_codes.UNUSABLE_FILE and one line saying why.

Every `eval_every` env-steps the policy goes out on /dpa/policy. When an evaluator listens,
each published policy's evaluation on /dpa/eval scores it as an anchor candidate, and the
first update after a task switch waits (at most `eval_wait_s`) for the evaluations of the
task left, so the anchor is chosen from the same candidates as in-process. TensorBoard
scalars go to OUT_DIR/tensorboard/learner.
"""

from __future__ import annotations

import json
import sys
import threading
import time
from pathlib import Path

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node

from dpa_learner.anchor_store import AnchorStoreError
from dpa_learner.config import LearnerConfig
from dpa_learner.continual_learner import ContinualLearner, how_far_back, restore_learner
from dpa_learner.detected_task import DetectedTask
from dpa_learner.tensorboard_log import TensorBoardLog
from dpa_msgs_py import contract
from dpa_msgs_py.batch_codec import decode_step, encode_action
from dpa_msgs_py.event_codec import (
    decode_events,
    encode_events,
    eval_result_from_event,
    task_change_from_event,
    update_stats_event,
)
from dpa_msgs_py.params import declare_parameters
from dpa_msgs_py.policy_codec import encode_policy
from dpa_msgs_py.record_log import MetricsLog
from dpa_msgs_py.records import (
    ActionBatch,
    BatchShape,
    Event,
    MalformedRecord,
    PolicyWeights,
    StepBatch,
    UpdateStats,
)
from dpa_runtime import float_kernels
from dpa_runtime.atomic_file import keep_rows
from dpa_runtime.lockstep import LockstepEndpoint
from dpa_runtime.node_main import run_node

NAME = contract.LEARNER_NODE.name
DIAGNOSTICS_PERIOD_S = 1.0


class LearnerNode(Node):
    def __init__(self, **node_kwargs) -> None:
        super().__init__(contract.LEARNER_NODE.name, **node_kwargs)
        self.config = declare_parameters(self, LearnerConfig)
        self.config.validate()  # refused at start, not at the first batch
        self.out_dir = Path(self.config.out_dir)
        self.wait_for_evaluator = self.config.wait_for_evaluator
        self.declare_parameter(
            contract.ANCHOR_PIN_PARAMETER,
            "",
            ParameterDescriptor(
                description="id of the anchor to use after every task switch "
                "('' = the best of the previous task)"
            ),
        )
        self.out_dir.mkdir(parents=True, exist_ok=True)
        self._metrics = MetricsLog(self.out_dir / contract.METRICS_FILE)
        self._lock = threading.Lock()
        self.learner: ContinualLearner | None = None  # built on the first batch: it fixes N
        self._last_step_id: int | None = None
        self.finished = False
        self._pub_stats = self.create_publisher(
            contract.LEARNER_STATS.msg_type, contract.LEARNER_STATS.name, contract.LEARNER_STATS.qos
        )
        self._pub_policy = self.create_publisher(
            contract.POLICY.msg_type, contract.POLICY.name, contract.POLICY.qos
        )
        self.create_subscription(
            contract.EVAL.msg_type, contract.EVAL.name, self._on_eval, contract.EVAL.reader_qos
        )
        # the messages refused on each topic it reads (they broke the contract)
        self.malformed = dict.fromkeys((t.name for t in contract.READERS[NAME]), 0)
        self._pub_diag = self.create_publisher(
            contract.DIAGNOSTICS.msg_type, contract.DIAGNOSTICS.name, contract.DIAGNOSTICS.qos
        )
        self.create_timer(DIAGNOSTICS_PERIOD_S, self._publish_diagnostics)
        self._first: StepBatch | None = None  # the first batch, waiting for the evaluator
        self._first_since = 0.0
        self._held: StepBatch | None = None  # a batch waiting for evaluations (see must_wait)
        self._held_since = 0.0
        self._awaited = -1  # the last policy published to a listening evaluator (its eval index)
        self._evaluated = -1  # the last policy whose evaluation came back
        self._done_at: float | None = None
        self.create_timer(1.0, self._check_held)
        self._tensorboard = TensorBoardLog(self.out_dir / contract.TENSORBOARD_DIR / "learner")
        self.lockstep = LockstepEndpoint(
            f"{contract.LEARNER_NODE.name}_lockstep",
            contract.STEP,
            contract.ACTION,
            self._on_step,
            self.context,
        )
        for name, callback in (
            (contract.ANCHORS_LIST_SERVICE, self._on_list),
            (contract.ANCHORS_SAVE_SERVICE, self._on_save),
            (contract.ANCHORS_UNPIN_SERVICE, self._on_unpin),
        ):
            self.create_service(contract.service_type(), name, callback, qos_profile=contract.service_qos())
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.detected: DetectedTask | None = None
        if self.config.task_source == "detector":
            self.detected = DetectedTask(self.config.detector_method)
            self.create_subscription(
                contract.TASK_CHANGE.msg_type,
                contract.TASK_CHANGE.name,
                self._on_task_change,
                contract.TASK_CHANGE.reader_qos,
            )
        source = (
            f"{contract.TASK_CHANGE.name} ({self.config.detector_method})"
            if self.detected
            else "the sim's ground truth"
        )
        self.get_logger().info(
            f"waiting for {contract.STEP.name}; tasks from {source}; writing to {self.out_dir}"
        )

    # --- lockstep -------------------------------------------------------------------------

    def _refuse(self, topic: contract.Topic, what: str, err: Exception) -> None:
        self.malformed[topic.name] += 1
        self.get_logger().error(
            f"ignored a malformed {what} ({self.malformed[topic.name]} on {topic.name} so far): {err}",
            throttle_duration_sec=1.0,
        )

    def _on_step(self, msg) -> None:
        try:
            batch = decode_step(msg)
        except MalformedRecord as err:
            self._refuse(contract.STEP, "step batch", err)
            return
        with self._lock:
            if self.learner is not None and batch.shape != self.learner.shape:
                self._refuse(
                    contract.STEP, "step batch", f"{batch.shape}, the sim's are {self.learner.shape}"
                )
                return
            if self.finished or batch.step_id == self._last_step_id:
                return  # done, or the same latched batch seen twice
            self._last_step_id = batch.step_id
            if self.learner is None:
                self.learner = self._start_learner(batch.shape)
                if self._evaluator_missing():
                    self._first, self._first_since = batch, time.monotonic()
                    self.get_logger().info(
                        f"waiting for the evaluator to listen on {contract.POLICY.name} "
                        f"(at most {self.config.eval_wait_s:.0f} s)"
                    )
                    self._evaluator_timer = self.create_timer(0.1, self._check_evaluator)
                    return
            self._take(batch)

    def _take(self, batch: StepBatch) -> None:
        """A new batch for the learner: answered, or held for evaluations (the caller holds the lock)."""
        if self.learner.done:
            self._finish()
            return
        if self.detected is not None:
            batch = self.detected.relabel(batch)
        if self.learner.must_wait(batch):
            self._held, self._held_since = batch, time.monotonic()
            self.get_logger().info("task switch: waiting for the evaluations of the anchor candidates")
            return
        self._answer(batch)

    def _evaluator_missing(self) -> bool:
        return (
            self.wait_for_evaluator
            and self.config.eval_every > 0
            and self._pub_policy.get_subscription_count() == 0
        )

    def _check_evaluator(self) -> None:
        """Release the first batch once the evaluator is matched, or after eval_wait_s without it."""
        with self._lock:
            if self._first is None:
                return
            waited = time.monotonic() - self._first_since
            if self._evaluator_missing() and waited <= self.config.eval_wait_s:
                return
            self.destroy_timer(self._evaluator_timer)
            if self._evaluator_missing():
                self.get_logger().warning(
                    f"no evaluator on {contract.POLICY.name} within {self.config.eval_wait_s:.0f} s: "
                    "going on; policies nobody evaluates are scored by their training return"
                )
            batch, self._first = self._first, None
            self._take(batch)

    def _finish(self) -> None:
        """Done once the last policy's evaluation is back (at most `eval_wait_s` later), so that a
        driver that stops the evaluator when the learner exits loses none (the caller holds the lock)."""
        if self._done_at is None:  # the first time: the run's final policy, for dpa watch and the archive
            self._done_at = time.monotonic()
            self.learner.save_policy(self.out_dir / contract.POLICY_FILE)
        waited = time.monotonic() - self._done_at
        if self._evaluated >= self._awaited or waited > self.config.eval_wait_s:
            self.finished = True

    def _answer(self, batch: StepBatch) -> None:
        """Hand a batch to the learner and its actions to the sim (the caller holds the lock).
        The learner's bookkeeping comes after the publish: it runs while the sim steps."""
        actions = self.learner.act(batch)
        self.lockstep.publisher.publish(encode_action(ActionBatch(batch.step_id, actions)))
        self.learner.digest()

    def _release_held(self) -> None:
        batch, self._held = self._held, None
        self._answer(batch)

    def _check_held(self) -> None:
        with self._lock:
            if self._done_at is not None:
                self._finish()
            if self._held is not None and time.monotonic() - self._held_since > self.config.eval_wait_s:
                gone = self.learner.stop_waiting()
                self.get_logger().warning(
                    f"no evaluation of policies {gone} within {self.config.eval_wait_s:.0f} s "
                    "(is evaluator_node running?): going on without them"
                )
                self._release_held()

    def _on_policy(self, weights: PolicyWeights) -> bool:
        """Publish a policy; True when an evaluator listens (its results will come back)."""
        self._pub_policy.publish(encode_policy(weights))
        if self._pub_policy.get_subscription_count() == 0:
            return False
        self._awaited = weights.eval_index
        return True

    def _events(self, msg, topic: contract.Topic, decode):
        """The records of an event message; a message with a status that does not decode, or
        with none, is counted once as malformed (the statuses that decode are still used)."""
        records, bad = [], None if msg.status else "a message without a status"
        for event in decode_events(msg):
            try:
                records.append(decode(event))
            except MalformedRecord as err:
                bad = err
        if bad is not None:
            self._refuse(topic, "event", bad)
        return records

    def _on_eval(self, msg) -> None:
        for result in self._events(msg, contract.EVAL, eval_result_from_event):
            with self._lock:
                if self.learner is None:
                    continue
                self._evaluated = max(self._evaluated, result.eval_index)
                saved = self.learner.on_eval(result)
                if saved:
                    self.get_logger().info(
                        f"anchor candidate {saved}: evaluated {result.return_mean:.1f} "
                        f"on {result.task} at {result.env_steps} env-steps"
                    )
                if self._held is not None and not self.learner.must_wait(self._held):
                    self._release_held()

    def _start_learner(self, shape: BatchShape) -> ContinualLearner:
        """A new learner, or the one of the last checkpoint in out_dir (after a crash or a kill),
        or of the one before it when the last cannot be used. StateFileError (the node stops,
        saying why in one line) when neither can, or when an anchor it needs cannot be used."""
        checkpoint = self.out_dir / contract.CHECKPOINT_FILE

        def fresh() -> ContinualLearner:
            return ContinualLearner(
                self.config,
                shape,
                self.out_dir / self.config.anchor.store_dir,
                on_metrics=self._on_metrics,
                checkpoint_path=checkpoint,
                on_policy=self._on_policy,
            )

        restored = restore_learner(checkpoint, fresh)
        learner = fresh() if restored is None else restored.value
        self.get_logger().info(f"float kernels: {self.config.float_kernels} ({float_kernels.describe()})")
        if restored is not None:
            metrics = self.out_dir / contract.METRICS_FILE
            if restored.newest_problem is not None:
                self.get_logger().warning(restored.fallback_line(how_far_back(learner, metrics)))
            # An update logged after the checkpoint (killed between the two writes) is made again.
            self._metrics.close()
            keep_rows(metrics, lambda row: row["update"] <= learner.updates)
            self._metrics = MetricsLog(metrics)
            self.get_logger().info(
                f"resumed from {restored.path}: update {learner.updates}, "
                f"{learner.env_steps} env-steps, task {learner.task}, anchors {learner.anchor_ids}"
            )
            if self.detected is not None and learner.task and not self.detected.changes:
                self.detected.task = learner.task  # no newer event yet: go on where it stopped
        return learner

    def _on_task_change(self, msg) -> None:
        for change in self._events(msg, contract.TASK_CHANGE, task_change_from_event):
            with self._lock:
                if self.detected.on_change(change):
                    self.get_logger().info(
                        f"task change from {change.method}: {change.from_task} -> "
                        f"{change.to_task} at env-step {change.env_steps}"
                    )

    def _on_metrics(self, stats: UpdateStats) -> None:
        self._metrics.write(stats)
        self._tensorboard.update(stats)
        self._pub_stats.publish(
            encode_events(
                [update_stats_event(stats)], contract.LEARNER_NODE.name, self.get_clock().now().to_msg()
            )
        )

    def _publish_diagnostics(self) -> None:
        with self._lock:
            learner = self.learner
            values = {
                "updates": str(learner.updates if learner else 0),
                "env_steps": str(learner.env_steps if learner else 0),
                "task": learner.task if learner else "",
                contract.MALFORMED_KEY: str(sum(self.malformed.values())),
                **{f"{contract.MALFORMED_KEY}.{t}": str(n) for t, n in self.malformed.items()},
            }
        message = f"{values['updates']} updates, {values[contract.MALFORMED_KEY]} malformed messages refused"
        self._pub_diag.publish(
            encode_events([Event(NAME, message, values)], NAME, self.get_clock().now().to_msg())
        )

    # --- the anchor store -------------------------------------------------------------------

    def _store_reply(self, response, action):
        with self._lock:
            if self.learner is None:
                response.success, response.message = (
                    False,
                    "no batch received yet: the learner has not started",
                )
                return response
            try:
                response.message = action(self.learner)
                response.success = True
            except (ValueError, KeyError, AnchorStoreError) as err:
                response.success, response.message = False, str(err)
        return response

    def _on_list(self, request, response):
        def listing(learner: ContinualLearner) -> str:
            pinned = learner.store.pinned
            return json.dumps(
                [
                    {**e.__dict__, "pinned": pinned is not None and e.id == pinned.id}
                    for e in learner.store.list()
                ]
            )

        return self._store_reply(response, listing)

    def _on_save(self, request, response):
        return self._store_reply(response, lambda learner: learner.save_candidate())

    def _on_unpin(self, request, response):
        def unpin(learner: ContinualLearner) -> str:
            learner.store.unpin()
            return "no anchor pinned: the best of the previous task is used"

        return self._store_reply(response, unpin)

    def _on_set_parameters(self, params) -> SetParametersResult:
        for p in params:
            if p.name == contract.ANCHOR_PIN_PARAMETER and p.value:
                with self._lock:
                    if self.learner is None:
                        return SetParametersResult(successful=False, reason="the learner has not started yet")
                    try:
                        self.learner.store.pin(p.value)
                    except (KeyError, ValueError, AnchorStoreError) as err:
                        return SetParametersResult(successful=False, reason=f"cannot pin {p.value!r}: {err}")
        return SetParametersResult(successful=True)

    def destroy_node(self) -> None:
        self._metrics.close()
        self._tensorboard.close()
        self.lockstep.destroy()
        super().destroy_node()


def main(args: list[str] | None = None) -> int:
    return run_node("learner_node", LearnerNode, args, until=lambda node: node.finished)


if __name__ == "__main__":
    sys.exit(main())
