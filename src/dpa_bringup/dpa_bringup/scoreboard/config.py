"""What `dpa detect-eval` runs: its typed config (the command's flags are made from it)."""

from __future__ import annotations

from dataclasses import dataclass

from dpa_detector.config import METHODS, DetectorConfig
from dpa_msgs_py.params import option


@dataclass
class ScoreboardConfig:
    seed: int = option(0, "seeds the sims, the actions and the scripted flips")
    switch_every: int = option(100_000, "env-steps between task switches")
    switches: int = option(5, "task switches per stream (vanilla <-> bigleg)")
    num_envs: int = option(16, "cheetahs stepped together")
    max_delay: int = option(
        50_000, "env-steps after a switch within which an event detects it (and before the next switch)"
    )
    learning: bool = option(
        False,
        "add a stream acted by a PPO learner training from scratch on it (slow: ~10 min at the defaults)",
    )
    methods: list[str] = option(list(METHODS), f"the task-change detectors to score, any of {list(METHODS)}")
    flip_steps: int = option(2000, "batches of the flip stream (0: none)")
    torch_threads: int = option(
        1, "torch threads of the policy and the dynamics detector: one keeps runs comparable"
    )
    detector: DetectorConfig = option(DetectorConfig(), "the detectors' parameters, as detector_node's")

    def validate(self) -> None:
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown:
            raise ValueError(f"unknown methods {unknown}; known: {list(METHODS)}")
        if self.num_envs < 1 or self.switches < 0 or self.switch_every < self.num_envs or self.max_delay < 1:
            raise ValueError("need num_envs >= 1, switches >= 0, switch_every >= num_envs and max_delay >= 1")
        if self.switch_every % self.num_envs:
            raise ValueError(
                f"switch_every ({self.switch_every}) must be a multiple of num_envs ({self.num_envs})"
            )
        if self.flip_steps < 0:
            raise ValueError(f"flip_steps must be >= 0, got {self.flip_steps}")
