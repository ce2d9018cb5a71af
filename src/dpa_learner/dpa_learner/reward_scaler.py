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
        var = self._fold(self.returns)
        scaled = rewards / np.sqrt(var + EPS)
        self.returns[done] = 0.0
        return np.clip(scaled, -self.clip, self.clip)

    def _fold(self, returns: np.ndarray) -> float:
        """`self.stats.update` of the returns, bit for bit, and the new variance. The mean and
        variance of the batch are torch's reductions, the rest the same float64 operations in
        the same order on Python floats: as a dozen operations on 0-d tensors it cost several
        times the arithmetic of 64 envs, every batch (test_reward_scaler checks the equality)."""
        batch = torch.from_numpy(returns)
        batch_mean, batch_var = float(batch.mean()), float(batch.var(unbiased=False))
        n, count = float(len(returns)), float(self.stats.count)
        mean, var = float(self.stats.mean[0]), float(self.stats.var[0])
        total = count + n
        delta = batch_mean - mean
        m2 = var * count + batch_var * n + delta * delta * count * n / total
        self.stats.mean.fill_(mean + delta * n / total)
        self.stats.var.fill_(m2 / total)
        self.stats.count.fill_(total)
        return m2 / total

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"returns": torch.as_tensor(self.returns), **self.stats.state_dict()}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.returns = state["returns"].numpy().copy()
        self.stats.load_state_dict({k: v for k, v in state.items() if k != "returns"})
