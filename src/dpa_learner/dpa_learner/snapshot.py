"""A frozen copy of a policy (an anchor) and the DPA penalty KL(pi_anchor || pi_theta).

A snapshot copies the weights AND the observation-normaliser statistics: the live
normaliser keeps moving after a task switch, and the anchor must keep seeing states the way
it did when it was good, so it normalises raw observations with its own statistics.
"""

from __future__ import annotations

import copy

import torch
from torch.distributions import Normal

from dpa_learner.policy import ActorCritic


class PolicySnapshot:
    def __init__(self, policy: ActorCritic) -> None:
        self.policy = copy.deepcopy(policy)
        self.policy.requires_grad_(False)

    @classmethod
    def from_state_dict(cls, state: dict[str, torch.Tensor]) -> PolicySnapshot:
        return cls(ActorCritic.from_state_dict(state))

    def state_dict(self) -> dict[str, torch.Tensor]:
        """Plain tensors (weights and normaliser statistics), detached copies."""
        return {k: v.detach().clone() for k, v in self.policy.state_dict().items()}

    @torch.no_grad()
    def distribution(self, raw_obs: torch.Tensor) -> Normal:
        """pi_anchor(. | s) for raw observations, normalised with the snapshot's own statistics."""
        return self.policy.distribution(raw_obs)


def kl_anchor_to_policy(
    anchor_mean: torch.Tensor, anchor_std: torch.Tensor, mean: torch.Tensor, std: torch.Tensor
) -> torch.Tensor:
    """KL(anchor || theta) of diagonal Gaussians: summed over action dims, averaged over states.

    Per dimension, KL(N(m_a, s_a) || N(m, s)) = log(s / s_a) + (s_a^2 + (m_a - m)^2) / (2 s^2) - 1/2
                                          = ((s_a / s)^2 + (m_a - m)^2 / s^2 - 1 - log (s_a / s)^2) / 2.
    The expectation is under the anchor: theta is pushed to cover every action the anchor
    takes (mass-covering), which is the direction the DPA penalty asks for.
    """
    variance_ratio = anchor_std.square() / std.square()
    mean_gap = (anchor_mean - mean).square() / std.square()
    per_dim = 0.5 * (variance_ratio + mean_gap - 1.0 - torch.log(variance_ratio))
    return per_dim.sum(-1).mean()
