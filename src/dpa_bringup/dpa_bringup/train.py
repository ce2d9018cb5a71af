"""`dpa train`: a continual-learning run from a config, in-process or through the ROS nodes.

The sim (SimSession), the learner (ContinualLearner) and the evaluator (evaluate_policy) are
the very cores the nodes run; in-process they are simply called in turn. One JSON object per
PPO update goes to DIR/metrics.jsonl, one per evaluated task of a policy to DIR/eval.jsonl
(with `eval_every` > 0), TensorBoard scalars to DIR/tensorboard; a progress line to stderr.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from dpa_bringup.node_group import NodeDied, NodeGroup
from dpa_bringup.node_process import ros_args
from dpa_bringup.run_checkpoint import RunCheckpointError, load_run_checkpoint, save_run_checkpoint
from dpa_bringup.run_config import load_evaluator_config
from dpa_bringup.run_folder import config_doc, nothing_to_do
from dpa_bringup.run_lock import run_holding
from dpa_evaluator.config import EvaluatorConfig
from dpa_evaluator.evaluation import evaluate_policy
from dpa_evaluator.evaluation_log import EvaluationLog
from dpa_learner.config import LearnerConfig
from dpa_learner.continual_learner import ContinualLearner
from dpa_learner.detected_task import DetectedTask
from dpa_learner.tensorboard_log import TensorBoardLog
from dpa_msgs_py import contract
from dpa_msgs_py.params import nest, to_flat
from dpa_msgs_py.record_log import MetricsFollower, MetricsLog, append_record
from dpa_msgs_py.records import PolicyWeights, StepBatch, UpdateStats
from dpa_runtime import float_kernels
from dpa_runtime.atomic_file import keep_rows
from dpa_runtime.run_status import FINISHED, RUNNING, RunStatus, read_status, source_commit, write_status
from dpa_sim.config import SimConfig
from dpa_sim.sim_session import SimSession

if TYPE_CHECKING:  # dpa_detector (torch, scikit-learn) is imported only by runs that use it
    from dpa_detector.config import DetectorConfig


def print_progress(stats: UpdateStats, total_steps: int) -> None:
    bar = "#" * int(30 * stats.env_steps / total_steps)

    def fmt(value: float | None, spec: str) -> str:
        return "n/a" if value is None else format(value, spec)

    print(
        f"\r[{bar:<30}] {stats.env_steps:>9}/{total_steps} {stats.task:>8} "
        f"return {fmt(stats.episode_return_mean, '8.1f')} lambda {stats.anchor_lambda:.2f} "
        f"kl {fmt(stats.kl_anchor, '.4f')} {stats.env_steps_per_s:7.0f} steps/s",
        end="",
        file=sys.stderr,
        flush=True,
    )


class MetricsWriter(MetricsLog):
    """metrics.jsonl, plus the progress line."""

    def __init__(self, path: Path, total_steps: int, progress: bool = True) -> None:
        super().__init__(path)
        self.total_steps = total_steps
        self.progress = progress

    def __call__(self, stats: UpdateStats) -> None:
        self.write(stats)
        if self.progress:
            print_progress(stats, self.total_steps)

    def close(self) -> None:
        super().close()
        if self.progress:
            print(file=sys.stderr)


def write_params_file(
    path: Path,
    sim_cfg: SimConfig,
    learner_cfg: LearnerConfig,
    out: Path,
    detector_cfg: DetectorConfig | None = None,
    evaluator_cfg: EvaluatorConfig | None = None,
) -> None:
    """One ROS parameter file for the nodes of a `--ros` run."""
    # the evaluator started beside it scores every policy, from the first, as in-process
    learner = nest(to_flat(learner_cfg)) | {
        "out_dir": str(out),
        "wait_for_evaluator": evaluator_cfg is not None,
    }
    doc = {
        contract.SIM_NODE.name: {"ros__parameters": nest(to_flat(sim_cfg))},
        contract.LEARNER_NODE.name: {"ros__parameters": learner},
    }
    if evaluator_cfg is not None:
        evaluator = nest(to_flat(evaluator_cfg)) | {"out_dir": str(out)}
        doc[contract.EVALUATOR_NODE.name] = {"ros__parameters": evaluator}
    if detector_cfg is not None:
        doc[contract.DETECTOR_NODE.name] = {"ros__parameters": nest(to_flat(detector_cfg))}
    path.write_text(yaml.safe_dump(doc, sort_keys=False))


def train_with_ros(
    sim_cfg: SimConfig,
    learner_cfg: LearnerConfig,
    out: Path,
    progress: bool = True,
    timeout_s: float | None = None,
    detector_cfg: DetectorConfig | None = None,
    evaluator_cfg: EvaluatorConfig | None = None,
) -> int:
    """The same run through sim_node and learner_node (and detector_node, configured by
    `detector_cfg`, when the learner follows a detector; evaluator_node, configured by
    `evaluator_cfg`, when it publishes policies), each a process, on a domain of their own.
    The run holds `out`'s lock (`run_lock`) while it runs."""
    return run_holding(
        out,
        "dpa train",
        lambda: _train_with_ros(sim_cfg, learner_cfg, out, progress, timeout_s, detector_cfg, evaluator_cfg),
    )


def _train_with_ros(
    sim_cfg: SimConfig,
    learner_cfg: LearnerConfig,
    out: Path,
    progress: bool,
    timeout_s: float | None,
    detector_cfg: DetectorConfig | None,
    evaluator_cfg: EvaluatorConfig | None,
) -> int:
    try:
        float_kernels.use(learner_cfg.float_kernels)  # the nodes inherit it
    except float_kernels.FloatKernelsError as err:
        print(f"dpa train: {err}", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    params = out / contract.PARAMS_FILE
    follows_detector = learner_cfg.task_source == "detector"
    evaluates = learner_cfg.eval_every > 0
    evaluator_cfg = (
        (evaluator_cfg or load_evaluator_config(None, sim_cfg, learner_cfg)) if evaluates else None
    )
    write_params_file(
        params, sim_cfg, learner_cfg, out, detector_cfg if follows_detector else None, evaluator_cfg
    )
    metrics = out / contract.METRICS_FILE
    for stale in (metrics, out / contract.EVAL_FILE):
        stale.unlink(missing_ok=True)
    follower = MetricsFollower(metrics)
    args = ros_args(params_file=params)
    t0 = time.monotonic()

    def show_progress() -> None:
        for row in follower.new_rows():
            if progress:
                print_progress(row, learner_cfg.total_env_steps)

    with NodeGroup(out) as nodes:
        if follows_detector:
            nodes.start(contract.DETECTOR_NODE, args)
        if evaluates:  # before the learner: it must be listening when the first policy goes out
            nodes.start(contract.EVALUATOR_NODE, args)
        nodes.start(contract.SIM_NODE, args)
        learner = nodes.start(contract.LEARNER_NODE, args)
        try:
            nodes.wait(learner, show_progress, timeout_s)
        except (NodeDied, TimeoutError) as err:
            print(f"\ndpa train: {err}", file=sys.stderr)
            return 1
    if progress:
        print(file=sys.stderr)
    print(
        f"dpa train --ros: done in {time.monotonic() - t0:.0f} s on ROS domain {nodes.domain_id}; "
        f"metrics in {metrics}, "
        f"node logs in {out}",
        file=sys.stdout if progress else sys.stderr,
    )
    return 0


class TaskLabeller:
    """The task the learner is told. Oracle: each batch as the sim labels it. Detector: the
    detector runs on every batch first and the batch gets its label, as detector_node and
    learner_node do over DDS; with `changes_log`, every change it reports is appended there
    (task_changes.jsonl: what the report scores against the true switches), with
    `alarms_log` what it concluded from each alarm and why (alarms.jsonl, AlarmDecision)."""

    def __init__(
        self,
        learner_cfg: LearnerConfig,
        detector_cfg: DetectorConfig | None = None,
        changes_log: Path | None = None,
        alarms_log: Path | None = None,
    ) -> None:
        self.detector = None
        if learner_cfg.task_source == "oracle":
            return
        from dpa_detector.config import DetectorConfig
        from dpa_detector.detection_session import make_detector

        self.detector = make_detector(learner_cfg.detector_method, detector_cfg or DetectorConfig())
        self.detected = DetectedTask(learner_cfg.detector_method)
        self.changes_log, self.alarms_log = changes_log, alarms_log
        self.last_step_id = -1  # of the last batch the detector saw

    @property
    def resumable(self) -> bool:
        """Whether a run checkpoint can hold this labeller (the dynamics detector's state)."""
        return self.detector is None or hasattr(self.detector, "state_dict")

    def __call__(self, batch: StepBatch) -> StepBatch:
        if self.detector is None:
            return batch
        for change in self.detector.observe(batch):
            self.detected.on_change(change)
            if self.changes_log is not None:
                append_record(self.changes_log, change)
        for decision in self.detector.pop_decisions():
            if self.alarms_log is not None:
                append_record(self.alarms_log, decision)
        self.last_step_id = batch.step_id
        return self.detected.relabel(batch)

    def state_dict(self) -> dict:
        if self.detector is None:
            return {}
        return {
            "detector": self.detector.state_dict(),
            "task": self.detected.task,
            "changes": self.detected.changes,
            "last_step_id": self.last_step_id,
        }

    def load_state_dict(self, state: dict) -> None:
        """Where a checkpoint left it; changes logged after that checkpoint are dropped from
        the log, since the resumed run reports them again."""
        if self.detector is None:
            return
        self.detector.load_state_dict(state["detector"])
        self.detected.task, self.detected.changes = state["task"], state["changes"]
        self.last_step_id = state["last_step_id"]
        for log in (self.changes_log, self.alarms_log):
            if log is not None:
                keep_rows(log, lambda row: row["step_id"] <= self.last_step_id)


class InProcessEvaluator:
    """The evaluator's core called in turn: the policies the learner published since the last
    batch are evaluated, logged to eval.jsonl and TensorBoard, and handed back to the learner
    before it sees the next batch (so it never waits)."""

    def __init__(self, config: EvaluatorConfig, out: Path, purge_step: int | None = None) -> None:
        self.config = config
        self.log = EvaluationLog(out, purge_step)
        self.queue: list[PolicyWeights] = []

    def publish(self, weights: PolicyWeights) -> bool:
        self.queue.append(weights)
        return True  # its evaluation comes back before the next batch

    def evaluate_queued(self, learner: ContinualLearner) -> None:
        while self.queue:
            results = evaluate_policy(self.queue.pop(0), self.config)
            self.log.write(results)
            for result in results:
                learner.on_eval(result)

    def close(self) -> None:
        self.log.close()


def train_in_process(
    sim_cfg: SimConfig,
    learner_cfg: LearnerConfig,
    out: Path,
    progress: bool = True,
    detector_cfg: DetectorConfig | None = None,
    evaluator_cfg: EvaluatorConfig | None = None,
    resume: bool = False,
    record_stream: Path | None = None,
) -> int:
    """`detector_cfg` configures the detector a `task_source: detector` run follows (default:
    its defaults); `evaluator_cfg` the evaluation of a run with `eval_every` > 0 (default: its
    defaults on the sim's bodies). With `resume`, an interrupted run in `out` goes on from its
    last checkpoint (taken at the first update `checkpoint_every_s` after the one before) with
    the numbers it would have had. With `record_stream`, a new folder, every batch the
    learner (and a detector) reads is saved there too (`dpa_detector.recorded_stream`), from
    the run's start: not with `resume`. The run holds `out`'s lock (`run_lock`) while it runs."""
    if record_stream is not None and resume:
        raise ValueError(
            "a stream is recorded from a run's start: record_stream and resume exclude each other"
        )
    return run_holding(
        out,
        "dpa train",
        lambda: _train_in_process(
            sim_cfg, learner_cfg, out, progress, detector_cfg, evaluator_cfg, resume, record_stream
        ),
    )


def _train_in_process(
    sim_cfg: SimConfig,
    learner_cfg: LearnerConfig,
    out: Path,
    progress: bool,
    detector_cfg: DetectorConfig | None,
    evaluator_cfg: EvaluatorConfig | None,
    resume: bool,
    record_stream: Path | None,
) -> int:
    if (code := nothing_to_do(out, sim_cfg, learner_cfg, resume)) is not None:
        return code
    try:
        float_kernels.use(learner_cfg.float_kernels)  # before a detector's model makes torch choose
    except float_kernels.FloatKernelsError as err:
        print(f"dpa train: {err}", file=sys.stderr)
        return 2
    stream = None
    if record_stream is not None:
        from dpa_detector.recorded_stream import StreamError, StreamWriter

        try:
            stream = StreamWriter(record_stream, list(sim_cfg.tasks))
        except StreamError as err:
            print(f"dpa train: {err}", file=sys.stderr)
            return 2
    labeller = TaskLabeller(
        learner_cfg, detector_cfg, out / contract.TASK_CHANGES_FILE, out / contract.ALARMS_FILE
    )
    if resume and not labeller.resumable:
        print(
            f"dpa train: an in-process run that follows the {learner_cfg.detector_method} detector "
            "cannot resume: only the dynamics detector's state is checkpointed",
            file=sys.stderr,
        )
        return 2
    out.mkdir(parents=True, exist_ok=True)
    checkpoint_file = out / contract.RUN_CHECKPOINT_FILE
    status = read_status(out) if resume else None
    resuming = status is not None and checkpoint_file.exists()
    if not resuming:
        logs = (contract.METRICS_FILE, contract.EVAL_FILE, contract.TASK_CHANGES_FILE, contract.ALARMS_FILE)
        for stale in (*(out / name for name in logs), checkpoint_file):
            stale.unlink(missing_ok=True)
        (out / contract.CONFIG_FILE).write_text(json.dumps(config_doc(sim_cfg, learner_cfg), indent=2))
        status = RunStatus(RUNNING, source_commit(), total_env_steps=learner_cfg.total_env_steps)

    session = SimSession(sim_cfg)
    learner = ContinualLearner(
        learner_cfg,
        session.current.batch.shape,
        out / learner_cfg.anchor.store_dir,
        on_metrics=lambda row: None,
    )
    if resuming:
        try:
            load_run_checkpoint(checkpoint_file, session, learner, labeller)
        except RunCheckpointError as err:
            print(f"dpa train: cannot resume: {err}", file=sys.stderr)
            return 2
        keep_rows(out / contract.METRICS_FILE, lambda row: row["update"] <= learner.updates)
        keep_rows(out / contract.EVAL_FILE, lambda row: row["eval_index"] < learner.eval_index)
        status.resumes += 1
        print(
            f"dpa train: resuming {out} at env-step {learner.env_steps} (update {learner.updates})",
            file=sys.stderr,
        )
    purge = learner.env_steps + 1 if resuming else None  # TensorBoard drops what came after
    status.commit = status.commit or source_commit()
    write_status(out, status)

    writer = MetricsWriter(out / contract.METRICS_FILE, learner_cfg.total_env_steps, progress)
    tensorboard = TensorBoardLog(out / contract.TENSORBOARD_DIR / "learner", purge)
    evaluator = None
    if learner_cfg.eval_every:
        evaluator = InProcessEvaluator(
            evaluator_cfg or load_evaluator_config(None, sim_cfg, learner_cfg), out, purge
        )
        learner.on_policy = evaluator.publish

    def on_metrics(stats: UpdateStats) -> None:
        writer(stats)
        tensorboard.update(stats)

    learner.on_metrics = on_metrics  # the logs open once the run knows where it starts
    batch = session.current.batch
    t0 = time.monotonic()
    wall_before = status.wall_s
    updates_seen, last_checkpoint = learner.updates, t0
    try:
        while not learner.done:
            if stream is not None:
                stream.add(batch)
            # The learner's bookkeeping runs while the physics threads step.
            batch = session.step(learner.act(labeller(batch)), during=learner.digest).batch
            if evaluator is not None:
                evaluator.evaluate_queued(learner)
            if learner.updates != updates_seen:  # an update, and this step's bookkeeping, are done
                updates_seen = learner.updates
                if time.monotonic() - last_checkpoint >= learner_cfg.checkpoint_every_s and not learner.done:
                    save_run_checkpoint(checkpoint_file, session, learner, labeller)
                    status.env_steps, status.wall_s = learner.env_steps, wall_before + time.monotonic() - t0
                    write_status(out, status)
                    last_checkpoint = time.monotonic()
    finally:
        writer.close()
        tensorboard.close()
        if stream is not None:
            stream.close()
        if evaluator is not None:
            evaluator.close()
    status.state, status.env_steps = FINISHED, learner.env_steps
    status.wall_s = wall_before + time.monotonic() - t0
    write_status(out, status)
    checkpoint_file.unlink(missing_ok=True)
    print(
        f"dpa train: {learner.env_steps} env-steps, {learner.updates} updates "
        f"in {time.monotonic() - t0:.0f} s; "
        f"metrics in {out / contract.METRICS_FILE}, anchors in {learner.store.folder}",
        file=sys.stdout if progress else sys.stderr,
    )  # quiet runs (benchmarks) keep stdout for JSON
    return 0
