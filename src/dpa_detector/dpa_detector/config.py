"""The detector node's typed configuration (the `dpa_detector` section of config/detector.yaml)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from dpa_detector.dynamics_detector import DynamicsDetectorConfig
from dpa_detector.flip_detector import FlipDetectorConfig
from dpa_detector.reward_detector import RewardDetectorConfig
from dpa_detector.state_gmm_detector import StateGmmConfig
from dpa_msgs_py import contract
from dpa_msgs_py.params import load_params, option

METHODS = ("dynamics", "reward", "state_gmm")


@dataclass
class DetectorConfig:
    methods: list[str] = option(
        list(METHODS), f"task-change detectors to run side by side: any of {', '.join(METHODS)}"
    )
    torch_threads: int = option(
        1, "torch threads of the dynamics model (1: no contention with the sim's core, reproducible)"
    )
    step_queue_depth: int = option(
        1000, "step batches the subscription may queue while the detectors catch up"
    )
    diagnostics_period_s: float = option(1.0, "period of the /diagnostics status (s)")
    dynamics: DynamicsDetectorConfig = option(
        DynamicsDetectorConfig(), "ours: a learned model of s' from (s, a)"
    )
    reward: RewardDetectorConfig = option(
        RewardDetectorConfig(), "the seed paper's: a decline of episode returns"
    )
    state_gmm: StateGmmConfig = option(
        StateGmmConfig(), "the seed paper's: a GMM of the states, Mahalanobis distance"
    )
    flip: FlipDetectorConfig = option(
        FlipDetectorConfig(), "head or torso on the floor, or pitch past an angle"
    )

    def validate(self) -> None:
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown or len(set(self.methods)) != len(self.methods):
            raise ValueError(f"methods must be distinct names from {METHODS}, got {self.methods}")
        if self.step_queue_depth < 1 or self.diagnostics_period_s <= 0 or self.torch_threads < 1:
            raise ValueError("step_queue_depth and torch_threads must be >= 1 and diagnostics_period_s > 0")
        for method in self.methods:
            getattr(self, method).validate()
        self.flip.validate()


def load_detector_config(path: str | Path | None) -> DetectorConfig:
    """The `dpa_detector` section of a parameter or run file (the defaults where it has none),
    validated. Raises ConfigError or ValueError with the reason."""
    config = load_params(DetectorConfig, path, contract.DETECTOR_NODE.name)
    config.validate()
    return config
