"""What the detector node does, without ROS: every configured detector on every batch.

All methods see the same batches, so their events can be compared on one run; the node
and the offline scoreboard (`dpa detect-eval`) both drive a DetectionSession. A session's
state (`save_checkpoint` / `load_checkpoint`, the one before kept beside it) lets a restarted
detector_node go on where it was: the dynamics detector's models, phase and labels, and the
counters. Detectors without a state (reward, state_gmm) and the flip detector start again
from nothing.
"""

from __future__ import annotations

import dataclasses
import time
from collections import Counter
from dataclasses import dataclass, field
from pathlib import Path

import torch

from dpa_detector.change_detector import AlarmDecision, ChangeDetector
from dpa_detector.config import DetectorConfig
from dpa_detector.dynamics_detector import DynamicsResidualDetector
from dpa_detector.flip_detector import FlipDetector
from dpa_detector.reward_detector import RewardDeclineDetector
from dpa_detector.state_gmm_detector import StateGmmDetector
from dpa_msgs_py.records import BatchShape, FlipEvent, MalformedRecord, StepBatch, TaskChange
from dpa_runtime.state_file import Restored, read_torch, restore, save_torch

DETECTOR_CLASSES: dict[str, type[ChangeDetector]] = {
    "dynamics": DynamicsResidualDetector,
    "reward": RewardDeclineDetector,
    "state_gmm": StateGmmDetector,
}


def make_detector(method: str, config: DetectorConfig) -> ChangeDetector:
    return DETECTOR_CLASSES[method](getattr(config, method))


CHECKPOINT_KEYS = ("methods", "detectors", "counters")


@dataclass
class DetectionCounters:
    batches: int = 0
    env_steps: int = 0  # of the last batch seen: how far the detectors are (behind the sim, if they lag)
    step_id: int = -1  # of the last batch seen
    missed: int = 0  # batches that never reached the detectors: gaps in the sim's step ids
    changes: Counter = field(default_factory=Counter)  # per method
    flips: int = 0
    recoveries: int = 0
    malformed: int = 0
    busy_s: float = 0.0  # time spent in the detectors


class DetectionSession:
    def __init__(self, config: DetectorConfig) -> None:
        config.validate()
        self.config = config
        torch.set_num_threads(config.torch_threads)
        self.detectors = [make_detector(m, config) for m in config.methods]
        self.flip_detector = FlipDetector(config.flip)
        self.counters = DetectionCounters()
        self.shape: BatchShape | None = None  # the stream's, fixed by its first batch

    def observe(self, batch: StepBatch) -> tuple[list[TaskChange], list[FlipEvent]]:
        """Every detector's events on `batch`; MalformedRecord (nothing changed) for a batch
        of another shape than the stream's first: the detectors' models are built for that."""
        if self.shape is not None and batch.shape != self.shape:
            raise MalformedRecord(f"batch of shape {batch.shape}, the stream's is {self.shape}")
        self.shape = batch.shape
        t0 = time.perf_counter()
        changes = [c for d in self.detectors for c in d.observe(batch)]
        flips = self.flip_detector.observe(batch)
        c = self.counters
        c.busy_s += time.perf_counter() - t0
        c.batches += 1
        if c.step_id >= 0 and batch.step_id > c.step_id + 1:  # a smaller id: the sim started afresh
            c.missed += batch.step_id - c.step_id - 1
        c.env_steps, c.step_id = batch.env_steps, batch.step_id
        c.changes.update(ch.method for ch in changes)
        c.flips += sum(f.kind == "flip" for f in flips)
        c.recoveries += sum(f.kind == "recovery" for f in flips)
        return changes, flips

    def pop_decisions(self) -> list[AlarmDecision]:
        """Every detector's alarm decisions since the last call (see `ChangeDetector`)."""
        return [d for detector in self.detectors for d in detector.pop_decisions()]

    def tasks(self) -> dict[str, str]:
        """Each method's label of the current task."""
        return {d.method: d.task for d in self.detectors}

    def phases(self) -> dict[str, str]:
        """Each method's phase (a detector still warming up judges nothing yet)."""
        return {d.method: d.phase for d in self.detectors}

    def resumable_methods(self) -> list[str]:
        """The methods whose detector a checkpoint holds."""
        return [d.method for d in self.detectors if hasattr(d, "state_dict")]

    def state_dict(self) -> dict:
        counters = dataclasses.asdict(self.counters)
        counters["changes"] = dict(self.counters.changes)
        return {
            "methods": list(self.config.methods),
            "detectors": {d.method: d.state_dict() for d in self.detectors if hasattr(d, "state_dict")},
            "counters": counters,
        }

    def load_state_dict(self, state: dict) -> None:
        """Where `state_dict()` was; ValueError (or another of `state_file.MISFIT_ERRORS`) for
        the state of another configuration."""
        if state.get("methods") != list(self.config.methods):
            raise ValueError(
                f"it holds the methods {state.get('methods')}, this detector runs {self.config.methods}"
            )
        for d in self.detectors:
            if d.method in state["detectors"]:
                d.load_state_dict(state["detectors"][d.method])
        counters = dict(state["counters"])
        counters["changes"] = Counter(counters["changes"])
        self.counters = DetectionCounters(**counters)


def save_checkpoint(session: DetectionSession, path: str | Path) -> None:
    """The session's state to `path`, atomically: a crash mid-write leaves the last one whole
    (and the one before it, kept as detector_checkpoint.prev.pt)."""
    save_torch(Path(path), session.state_dict())


def load_checkpoint(config: DetectorConfig, path: str | Path) -> Restored[DetectionSession] | None:
    """A session of `config` restored from `path`, or from the checkpoint before it when that
    one cannot be used (`Restored` says which and why); None when there is neither.
    StateFileError, saying why in one line, when neither can be used."""

    def session_of(state: dict) -> DetectionSession:
        session = DetectionSession(config)  # fresh for each file: one that did not fit may have loaded half
        session.load_state_dict(state)
        return session

    return restore(
        Path(path), lambda file: read_torch(file, "a detector checkpoint", CHECKPOINT_KEYS), session_of
    )
