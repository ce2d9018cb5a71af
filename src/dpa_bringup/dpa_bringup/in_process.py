"""An in-process run: the sim, the learner, the evaluator and a detector called in turn.

`dpa_bringup.train.train_in_process` comes here once the run's folder has passed its checks.
The cores are the very ones the nodes run, so the numbers are those of a run through ROS.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from dpa_bringup.progress_line import print_progress
from dpa_bringup.run_checkpoint import load_run_checkpoint, read_run_checkpoint, save_run_checkpoint
from dpa_bringup.run_folder import RunRefused, config_doc
from dpa_bringup.run_plan import RunPlan
from dpa_bringup.task_labeller import TaskLabeller
from dpa_evaluator.config import EvaluatorConfig
from dpa_evaluator.policy_evaluator import PolicyEvaluator
from dpa_learner.continual_learner import ContinualLearner, how_far_back
from dpa_learner.tensorboard_log import TensorBoardLog
from dpa_msgs_py import contract
from dpa_msgs_py.record_log import MetricsLog
from dpa_msgs_py.records import PolicyWeights, UpdateStats
from dpa_runtime.atomic_file import keep_rows
from dpa_runtime.run_status import FINISHED, RUNNING, RunStatus, read_status, source_commit, write_status
from dpa_runtime.state_file import RESTORE_OR_START_AFRESH, StateFileError, previous_of, restore
from dpa_sim.sim_session import SimSession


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


class InProcessEvaluator:
    """The evaluator's core called in turn: the policies the learner published since the last
    batch are evaluated, logged to eval.jsonl and TensorBoard, and handed back to the learner
    before it sees the next batch (so it never waits)."""

    def __init__(self, config: EvaluatorConfig, out: Path, purge_step: int | None = None) -> None:
        warn = lambda text: print(f"dpa train: {text}", file=sys.stderr)  # noqa: E731
        self.evaluator = PolicyEvaluator(config, out, warn, purge_step)
        self.queue: list[PolicyWeights] = []

    def publish(self, weights: PolicyWeights) -> bool:
        self.queue.append(weights)
        return True  # its evaluation comes back before the next batch

    def evaluate_queued(self, learner: ContinualLearner) -> None:
        while self.queue:
            for result in self.evaluator.evaluate(self.queue.pop(0)):
                learner.on_eval(result)

    def close(self) -> None:
        self.evaluator.close()


def run_in_process(plan: RunPlan, out: Path, progress: bool, resume: bool, record_stream: Path | None) -> int:
    """`train_in_process`'s run, its folder checked and locked; RunRefused (nothing run) when
    its stream folder or its resume cannot be taken."""
    stream = None
    if record_stream is not None:
        from dpa_detector.recorded_stream import StreamError, StreamWriter

        try:
            stream = StreamWriter(record_stream, list(plan.sim.tasks))
        except StreamError as err:
            raise RunRefused(str(err)) from err
    labeller = TaskLabeller(
        plan.learner, plan.detector, out / contract.TASK_CHANGES_FILE, out / contract.ALARMS_FILE
    )
    if resume and not labeller.resumable:
        raise RunRefused(
            f"an in-process run that follows the {plan.learner.detector_method} detector "
            "cannot resume: only the dynamics detector's state is checkpointed"
        )
    out.mkdir(parents=True, exist_ok=True)
    try:
        run = InProcessRun(plan, out, labeller, stream, progress)  # opens the anchor store
        try:
            run.start(resume)
            run.loop()
        finally:
            run.close()
    except StateFileError as err:  # a file the run goes on from (its checkpoint, run.json, anchors)
        raise RunRefused(f"{err}: {RESTORE_OR_START_AFRESH}") from None
    run.finish()
    print(
        f"dpa train: {run.learner.env_steps} env-steps, {run.learner.updates} updates "
        f"in {run.elapsed():.0f} s; "
        f"metrics in {out / contract.METRICS_FILE}, anchors in {run.learner.store.folder}",
        file=sys.stdout if progress else sys.stderr,
    )  # quiet runs (benchmarks) keep stdout for JSON
    return 0


class InProcessRun:
    """One in-process run's sim, learner, logs and checkpoints, from its start (or its last
    checkpoint) to its end."""

    def __init__(self, plan: RunPlan, out: Path, labeller: TaskLabeller, stream, progress: bool) -> None:
        self.plan, self.out, self.labeller, self.stream, self.progress = plan, out, labeller, stream, progress
        self.checkpoint_file = out / contract.RUN_CHECKPOINT_FILE
        self.session, self.learner = self._build()
        self.evaluator: InProcessEvaluator | None = None
        self.status: RunStatus | None = None
        self.logs: list = [] if stream is None else [stream]  # closed at the end, whatever happens
        self.t0 = time.monotonic()
        self.wall_before = 0.0

    def _build(self) -> tuple[SimSession, ContinualLearner]:
        session = SimSession(self.plan.sim)
        shape, store = session.current.batch.shape, self.out / self.plan.learner.anchor.store_dir
        return session, ContinualLearner(self.plan.learner, shape, store, on_metrics=lambda row: None)

    def start(self, resume: bool) -> None:
        """A new run, or the interrupted one resumed; StateFileError when it cannot resume."""
        status = read_status(self.out) if resume else None
        resuming = status is not None and self._restore(status)
        if not resuming:  # a new run, or one killed before its first checkpoint
            logs = (
                contract.METRICS_FILE,
                contract.EVAL_FILE,
                contract.TASK_CHANGES_FILE,
                contract.ALARMS_FILE,
            )
            stale = (self.checkpoint_file, previous_of(self.checkpoint_file))
            for path in (*(self.out / name for name in logs), *stale):
                path.unlink(missing_ok=True)
            doc = config_doc(self.plan.sim, self.plan.learner)
            (self.out / contract.CONFIG_FILE).write_text(json.dumps(doc, indent=2))
            status = RunStatus(RUNNING, source_commit(), total_env_steps=self.plan.learner.total_env_steps)
        status.commit = status.commit or source_commit()
        write_status(self.out, status)
        self.status, self.wall_before = status, status.wall_s
        self._open_logs(purge=self.learner.env_steps + 1 if resuming else None)

    def _restore(self, status: RunStatus) -> bool:
        """Go on from the run's checkpoint, or the one before it when that cannot be used;
        False when it has none (killed before its first). StateFileError when neither can."""
        restored = restore(self.checkpoint_file, read_run_checkpoint, self._resumed)
        if restored is None:
            return False
        learner = self.learner
        if restored.newest_problem is not None:
            back = how_far_back(learner, self.out / contract.METRICS_FILE)
            print(f"dpa train: {restored.fallback_line(back)}", file=sys.stderr)
        keep_rows(self.out / contract.METRICS_FILE, lambda row: row["update"] <= learner.updates)
        keep_rows(self.out / contract.EVAL_FILE, lambda row: row["eval_index"] < learner.eval_index)
        status.resumes += 1
        print(
            f"dpa train: resuming {self.out} at env-step {learner.env_steps} (update {learner.updates})",
            file=sys.stderr,
        )
        return True

    def _resumed(self, state: dict) -> None:
        """A fresh session and learner put where a checkpoint's `state` left them (fresh: a
        checkpoint that did not fit may have loaded half of itself into the last ones)."""
        session, learner = self._build()
        load_run_checkpoint(state, session, learner, self.labeller)
        self.session, self.learner = session, learner

    def _open_logs(self, purge: int | None) -> None:
        """metrics.jsonl, TensorBoard and eval.jsonl; a resumed run's TensorBoard drops what
        came after `purge`."""
        total = self.plan.learner.total_env_steps
        writer = MetricsWriter(self.out / contract.METRICS_FILE, total, self.progress)
        tensorboard = TensorBoardLog(self.out / contract.TENSORBOARD_DIR / "learner", purge)
        self.logs += [writer, tensorboard]
        if self.plan.runs(contract.EVALUATOR_NODE):
            self.evaluator = InProcessEvaluator(self.plan.evaluator, self.out, purge)
            self.learner.on_policy = self.evaluator.publish
            self.logs.append(self.evaluator)

        def on_metrics(stats: UpdateStats) -> None:
            writer(stats)
            tensorboard.update(stats)

        self.learner.on_metrics = on_metrics

    def loop(self) -> None:
        learner, every_s = self.learner, self.plan.learner.checkpoint_every_s
        batch = self.session.current.batch
        self.t0 = time.monotonic()
        updates_seen, last_checkpoint = learner.updates, self.t0
        while not learner.done:
            if self.stream is not None:
                self.stream.add(batch)
            # The learner's bookkeeping runs while the physics threads step.
            batch = self.session.step(learner.act(self.labeller(batch)), during=learner.digest).batch
            if self.evaluator is not None:
                self.evaluator.evaluate_queued(learner)
            if learner.updates != updates_seen:  # an update, and this step's bookkeeping, are done
                updates_seen = learner.updates
                if time.monotonic() - last_checkpoint >= every_s and not learner.done:
                    save_run_checkpoint(self.checkpoint_file, self.session, learner, self.labeller)
                    self._write_status()
                    last_checkpoint = time.monotonic()

    def elapsed(self) -> float:
        return time.monotonic() - self.t0

    def _write_status(self, state: str | None = None) -> None:
        self.status.env_steps, self.status.wall_s = self.learner.env_steps, self.wall_before + self.elapsed()
        self.status.state = state or self.status.state
        write_status(self.out, self.status)

    def close(self) -> None:
        for log in self.logs:
            log.close()

    def finish(self) -> None:
        self.learner.save_policy(self.out / contract.POLICY_FILE)
        self._write_status(FINISHED)
        for checkpoint in (self.checkpoint_file, previous_of(self.checkpoint_file)):
            checkpoint.unlink(missing_ok=True)
