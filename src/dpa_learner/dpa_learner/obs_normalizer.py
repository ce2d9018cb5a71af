"""Running mean and variance of observations, used to normalise what the networks see.

The statistics are merged batch by batch with the parallel form of Welford's algorithm
(Chan et al.), kept in float64 so that millions of steps do not wash out new data.
They are buffers of an `nn.Module`, so `state_dict()` is a dict of plain tensors.
"""

from __future__ import annotations

import torch
from torch import nn

EPS = 1e-8  # keeps the division finite for an observation that never varies


class ObsNormalizer(nn.Module):
    def __init__(self, obs_dim: int, clip: float = 10.0) -> None:
        super().__init__()
        # Before any data: mean 0, variance 1, so normalising only clips.
        self.register_buffer("mean", torch.zeros(obs_dim, dtype=torch.float64))
        self.register_buffer("var", torch.ones(obs_dim, dtype=torch.float64))
        self.register_buffer("count", torch.zeros((), dtype=torch.float64))
        self.register_buffer("clip", torch.tensor(float(clip), dtype=torch.float64))

    @torch.no_grad()
    def update(self, obs: torch.Tensor) -> None:
        """Fold a batch of observations (..., obs_dim) into the running statistics."""
        batch = obs.reshape(-1, self.mean.shape[0]).to(torch.float64)
        batch_count = batch.shape[0]
        if batch_count == 0:
            return
        batch_mean = batch.mean(dim=0)
        batch_var = batch.var(dim=0, unbiased=False)
        total = self.count + batch_count
        delta = batch_mean - self.mean
        # Sum of squared deviations of both parts, plus the part from their means differing.
        m2 = (
            self.var * self.count
            + batch_var * batch_count
            + delta.square() * self.count * batch_count / total
        )
        self.mean += delta * batch_count / total
        self.var.copy_(m2 / total)
        self.count.copy_(total)

    def forward(self, obs: torch.Tensor) -> torch.Tensor:
        """Normalised, clipped observations, as float32."""
        normalised = (obs.to(torch.float64) - self.mean) / torch.sqrt(self.var + EPS)
        return normalised.clamp(-self.clip, self.clip).to(torch.float32)
