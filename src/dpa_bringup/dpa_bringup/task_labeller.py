"""The task an in-process learner is told: the sim's label (oracle) or a detector's."""

from __future__ import annotations

from pathlib import Path

from dpa_detector.config import DetectorConfig
from dpa_learner.config import LearnerConfig
from dpa_learner.detected_task import DetectedTask
from dpa_msgs_py.record_log import append_record
from dpa_msgs_py.records import StepBatch
from dpa_runtime.atomic_file import keep_rows


class TaskLabeller:
    """The task the learner is told. Oracle: each batch as the sim labels it. Detector: the
    detector runs on every batch first and the batch gets its label, as detector_node and
    learner_node do over DDS; with `changes_log`, every change it reports is appended there
    (task_changes.jsonl: what the report scores against the true switches), with
    `alarms_log` what it concluded from each alarm and why (alarms.jsonl, AlarmDecision)."""

    def __init__(
        self,
        learner_cfg: LearnerConfig,
        detector_cfg: DetectorConfig,
        changes_log: Path | None = None,
        alarms_log: Path | None = None,
    ) -> None:
        self.detector = None
        if learner_cfg.task_source == "oracle":
            return
        from dpa_detector.detection_session import make_detector  # torch, scikit-learn: when used

        self.detector = make_detector(learner_cfg.detector_method, detector_cfg)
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
