"""Reward scaling: rewards divided by the running std of each env's discounted return.

HalfCheetah's rewards grow with skill (a fast runner earns ~10 per step); scaling keeps the
value targets near unit size all run long. The statistics are an ObsNormalizer of one
dimension over the discounted returns; only the std is used (the mean is not subtracted,
so the sign of a reward is kept). The returns restart at every episode end.
"""

from __future__ import annotations

import numpy as np
import torch

from dpa_learner.obs_normalizer import EPS, ObsNormalizer


class RewardScaler:
    def __init__(self, num_envs: int, gamma: float, clip: float = 10.0) -> None:
        self.gamma, self.clip = gamma, clip
        self.returns = np.zeros(num_envs)
        self.stats = ObsNormalizer(1)

    def scale(self, rewards: np.ndarray, done: np.ndarray) -> np.ndarray:
        self.returns = self.returns * self.gamma + rewards
        self.stats.update(torch.as_tensor(self.returns).reshape(-1, 1))
        scaled = rewards / np.sqrt(self.stats.var.item() + EPS)
        self.returns[done] = 0.0
        return np.clip(scaled, -self.clip, self.clip)

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"returns": torch.as_tensor(self.returns), **self.stats.state_dict()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.returns = state["returns"].numpy().copy()
        self.stats.load_state_dict({k: v for k, v in state.items() if k != "returns"})
