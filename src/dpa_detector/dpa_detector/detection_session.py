"""What the detector node does, without ROS: every configured detector on every batch.

All methods see the same batches, so their events can be compared on one run; the node
and the offline scoreboard (`dpa detect-eval`) both drive a DetectionSession.
"""

from __future__ import annotations

import time
from collections import Counter
from dataclasses import dataclass, field

import torch

from dpa_detector.change_detector import ChangeDetector
from dpa_detector.config import DetectorConfig
from dpa_detector.dynamics_detector import DynamicsResidualDetector
from dpa_detector.flip_detector import FlipDetector
from dpa_detector.reward_detector import RewardDeclineDetector
from dpa_detector.state_gmm_detector import StateGmmDetector
from dpa_msgs_py.records import FlipEvent, StepBatch, TaskChange

DETECTOR_CLASSES: dict[str, type[ChangeDetector]] = {
    "dynamics": DynamicsResidualDetector,
    "reward": RewardDeclineDetector,
    "state_gmm": StateGmmDetector,
}


def make_detector(method: str, config: DetectorConfig) -> ChangeDetector:
    return DETECTOR_CLASSES[method](getattr(config, method))


@dataclass
class DetectionCounters:
    batches: int = 0
    env_steps: int = 0  # of the last batch seen: how far the detectors are (behind the sim, if they lag)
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

    def observe(self, batch: StepBatch) -> tuple[list[TaskChange], list[FlipEvent]]:
        t0 = time.perf_counter()
        changes = [c for d in self.detectors for c in d.observe(batch)]
        flips = self.flip_detector.observe(batch)
        c = self.counters
        c.busy_s += time.perf_counter() - t0
        c.batches += 1
        c.env_steps = batch.env_steps
        c.changes.update(ch.method for ch in changes)
        c.flips += sum(f.kind == "flip" for f in flips)
        c.recoveries += sum(f.kind == "recovery" for f in flips)
        return changes, flips

    def tasks(self) -> dict[str, str]:
        """Each method's label of the current task."""
        return {d.method: d.task for d in self.detectors}
