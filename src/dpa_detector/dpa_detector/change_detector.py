"""The one interface every task-change detector implements.

A detector is fed every StepBatch of the sim, in order, and returns the task changes it
detects. It must never read `batch.task` (the sim's ground truth): that is what it is
scored against. Tasks are labelled by the detector itself, "task_0", "task_1", ...; a
detector that can recognise a task it has seen before reuses that task's label.

Transitions: for env i, a stepped batch k (not `is_reset`) holds the transition
(s = obs[i] of batch k-1, a = action[i] of batch k, s' = final_obs[i] of batch k). A batch
whose step id does not follow the previous one (a lost message, a late start) or a reset
batch carries no usable transition; `TransitionTracker` sorts that out once for all.

A detector that checks an alarm before it reports a change (the dynamics detector) also
keeps what it concluded from every alarm, with the evidence, for `pop_decisions`: the runs'
alarms.jsonl, and what tells a false alarm's cause afterwards.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from dpa_msgs_py.records import StepBatch, TaskChange, task_label


@dataclass
class Transitions:
    """The transitions of one batch, one row per env that made one."""

    obs: np.ndarray  # (M, obs_dim) s
    action: np.ndarray  # (M, act_dim) a
    next_obs: np.ndarray  # (M, obs_dim) s'
    reward: np.ndarray  # (M,)
    envs: np.ndarray  # (M,) which env each row came from


class TransitionTracker:
    """Turns the batch stream into (s, a, r, s') rows, skipping what cannot be trusted."""

    def __init__(self) -> None:
        self._last_step_id: int | None = None
        self._last_obs: np.ndarray | None = None

    def transitions(self, batch: StepBatch) -> Transitions | None:
        follows = self._last_step_id is not None and batch.step_id == self._last_step_id + 1
        prev = self._last_obs
        self._last_step_id, self._last_obs = batch.step_id, batch.obs
        if batch.is_reset or not follows or prev is None or prev.shape != batch.obs.shape:
            return None
        envs = np.arange(batch.num_envs)
        return Transitions(prev, batch.action, batch.final_obs, batch.reward, envs)

    def state_dict(self) -> dict:
        """The last batch's step id and observations (a NumPy array), for a checkpoint."""
        return {"step_id": self._last_step_id, "obs": self._last_obs}

    def load_state_dict(self, state: dict) -> None:
        self._last_step_id, self._last_obs = state["step_id"], state["obs"]


# What an alarm came to (AlarmDecision.outcome).
FALSE_ALARM, KNOWN_TASK, NEW_TASK = "false alarm", "known task", "new task"


@dataclass
class AlarmDecision:
    """What the detector concluded after one alarm, with its evidence (a row of alarms.jsonl):
    the confirm window's misfit under every task model, and the same models' misfit on the
    batches just before the alarm."""

    env_steps: int  # of the batch that ended the confirm window
    step_id: int
    task: str  # the label when the alarm fired
    score: float  # the CUSUM statistic that fired
    misfits: dict[str, float]  # the confirm window's misfit, per task model
    misfits_before: dict[str, float]  # the batches before the alarm ({} when there were too few)
    outcome: str  # FALSE_ALARM, KNOWN_TASK or NEW_TASK
    to_task: str  # the label from here on

    def describe(self) -> str:
        """One line: where, the misfits, and what came of it."""
        fits = " ".join(f"{k}={v:.2f}" for k, v in self.misfits.items())
        if self.misfits_before:
            fits += " (before: " + " ".join(f"{k}={v:.2f}" for k, v in self.misfits_before.items()) + ")"
        said = (
            "nothing (a false alarm)" if self.outcome == FALSE_ALARM else f"{self.to_task} ({self.outcome})"
        )
        return f"{self.env_steps:>8} alarm on {self.task} (score {self.score:.2f}): misfits {fits} -> {said}"


class ChangeDetector(ABC):
    """Feed batches with `observe`; it returns the task changes that batch made it detect."""

    method: str = ""
    # What the detector is doing now; those that learn the current task first (a warm-up)
    # name their phases, and judge nothing until it is over.
    phase: str = "watch"

    def __init__(self) -> None:
        self._tasks_seen = 1
        self.task = task_label(0)  # the detector's label of the current task

    @abstractmethod
    def observe(self, batch: StepBatch) -> list[TaskChange]: ...

    def pop_decisions(self) -> list[AlarmDecision]:
        """The alarms decided since the last call, oldest first (none: this detector reports
        every alarm as a change)."""
        return []

    def _change(
        self, batch: StepBatch, score: float, threshold: float, to_task: str | None = None
    ) -> TaskChange:
        """Record a change to `to_task` (a new label when None) and return its event."""
        if to_task is None:
            to_task = task_label(self._tasks_seen)
        if to_task == task_label(self._tasks_seen):
            self._tasks_seen += 1
        change = TaskChange(
            self.method, batch.env_steps, batch.step_id, self.task, to_task, float(score), float(threshold)
        )
        self.task = to_task
        return change
