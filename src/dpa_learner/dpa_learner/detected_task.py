"""The unsupervised setting: the learner's task is what a detector says it is.

With `task_source: detector` the learner is never told the task. It follows the task
changes of one detector method (/dpa/task_change) and relabels every batch with that
detector's current label (task_0, task_1, ...) before the learner sees it, so the learner's
own logic (anchor on a change, thresholds per task) is the same in both settings.
"""

from __future__ import annotations

import dataclasses

from dpa_msgs_py.records import StepBatch, TaskChange, task_label


class DetectedTask:
    def __init__(self, method: str, task: str = "") -> None:
        self.method = method
        self.task = task or task_label(0)  # detectors start by calling the first task task_0
        self.changes = 0

    def on_change(self, change: TaskChange) -> bool:
        """Follow `change` if it is our method's; True when the task label moved."""
        if change.method != self.method or change.to_task == self.task:
            return False
        self.task = change.to_task
        self.changes += 1
        return True

    def relabel(self, batch: StepBatch) -> StepBatch:
        return dataclasses.replace(batch, task=self.task)
