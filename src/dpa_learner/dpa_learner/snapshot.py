"""A frozen copy of a policy (an anchor), and the KL divergence of two diagonal Gaussians.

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


def gaussian_kl(
    p_mean: torch.Tensor, p_std: torch.Tensor, q_mean: torch.Tensor, q_std: torch.Tensor
) -> torch.Tensor:
    """KL(p || q) of diagonal Gaussians (..., N, A): summed over action dims, averaged over the
    N states; one value per leading index (a scalar for (N, A)).

    Per dimension, with p = N(m_p, s_p) and q = N(m_q, s_q),
        KL(p || q) = log(s_q / s_p) + (s_p^2 + (m_p - m_q)^2) / (2 s_q^2) - 1/2
                   = ((s_p / s_q)^2 + (m_p - m_q)^2 / s_q^2 - 1 - log (s_p / s_q)^2) / 2.
    The DPA penalty is KL(anchor || theta): the expectation is under the anchor, so theta is
    pushed to cover every action the anchor takes (mass-covering), the direction DPA asks for.
    """
    variance_ratio = p_std.square() / q_std.square()
    mean_gap = (p_mean - q_mean).square() / q_std.square()
    per_dim = 0.5 * (variance_ratio + mean_gap - 1.0 - torch.log(variance_ratio))
    return per_dim.sum(-1).mean(-1)
