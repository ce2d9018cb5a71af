"""The actor-critic for continuous actions, acting on raw observations.

* the observation normaliser is part of the policy, so a copy of the policy (an anchor)
  carries the statistics its weights were trained with;
* actor and critic are separate MLPs (tanh), orthogonally initialised as in CleanRL:
  gain sqrt(2) for hidden layers, 0.01 for the actor's output (near-zero initial means),
  1.0 for the critic's output;
* the action distribution is a diagonal Normal whose log-std is one learned vector,
  the same for every state.

The layer sizes can be read back off a state dict (`from_state_dict`), so a weight file
needs nothing beside its tensors.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn
from torch.distributions import Normal

from dpa_learner.obs_normalizer import ObsNormalizer


def _mlp(sizes: Sequence[int], out_gain: float, generator: torch.Generator) -> nn.Sequential:
    layers: list[nn.Module] = []
    for i, (n_in, n_out) in enumerate(zip(sizes[:-1], sizes[1:])):
        linear = nn.Linear(n_in, n_out)
        is_output = i == len(sizes) - 2
        nn.init.orthogonal_(linear.weight, gain=out_gain if is_output else math.sqrt(2), generator=generator)
        nn.init.zeros_(linear.bias)
        layers.append(linear)
        if not is_output:
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


@dataclass
class ActionSample:
    """Actions drawn at some observations, with the distribution and the normalised
    observations they were drawn from (all their log-probs and values need)."""

    actions: torch.Tensor
    dist: Normal
    normalised_obs: torch.Tensor


class ActorCritic(nn.Module):
    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        hidden_sizes: Sequence[int] = (64, 64),
        init_log_std: float = 0.0,
        obs_clip: float = 10.0,
        seed: int = 0,
    ) -> None:
        super().__init__()
        # A private generator: the same seed gives the same weights whatever else ran before.
        generator = torch.Generator().manual_seed(seed)
        self.obs_normalizer = ObsNormalizer(obs_dim, obs_clip)
        self.actor_mean = _mlp([obs_dim, *hidden_sizes, act_dim], out_gain=0.01, generator=generator)
        self.critic = _mlp([obs_dim, *hidden_sizes, 1], out_gain=1.0, generator=generator)
        self.actor_log_std = nn.Parameter(torch.full((act_dim,), float(init_log_std)))

    @classmethod
    def from_state_dict(cls, state: dict[str, torch.Tensor]) -> ActorCritic:
        """A policy with the layer sizes of `state` (an `ActorCritic.state_dict()`) and its values."""
        actor_keys = [k for k in state if k.startswith("actor_mean.") and k.endswith(".weight")]
        linear_weights = [state[k] for k in sorted(actor_keys, key=_layer_index)]
        if not linear_weights or "actor_log_std" not in state:
            raise ValueError("not an ActorCritic state dict: no actor_mean weights or actor_log_std")
        obs_dim = linear_weights[0].shape[1]
        hidden_sizes = [w.shape[0] for w in linear_weights[:-1]]
        act_dim = linear_weights[-1].shape[0]
        policy = cls(obs_dim, act_dim, hidden_sizes)
        policy.load_state_dict(state)  # strict: any missing, extra or mis-shaped tensor raises
        return policy

    @property
    def obs_dim(self) -> int:
        return self.obs_normalizer.mean.shape[0]

    @property
    def act_dim(self) -> int:
        return self.actor_log_std.shape[0]

    def distribution(self, obs: torch.Tensor) -> Normal:
        """pi(. | obs) for raw observations (..., obs_dim)."""
        return self._distribution(self.obs_normalizer(obs))

    def _distribution(self, normalised_obs: torch.Tensor) -> Normal:
        mean = self.actor_mean(normalised_obs)
        # No argument validation: the scale is exp(.) > 0 by construction, and the checks
        # cost more than the tiny networks themselves.
        return Normal(mean, self.actor_log_std.exp().expand_as(mean), validate_args=False)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """V(obs) for raw observations, shape (...)."""
        return self.critic(self.obs_normalizer(obs)).squeeze(-1)

    @torch.no_grad()
    def sample(self, obs: np.ndarray, generator: torch.Generator) -> ActionSample:
        """Draw one action per env row of `obs` (N, obs_dim): the raw Gaussian samples (clip
        them to the action bounds before stepping the env, and keep the unclipped ones for
        the update). Their log-probs and values come from `log_prob_and_value`, which a
        driver may call after the actions are on their way."""
        normalised = self.obs_normalizer(torch.as_tensor(obs, dtype=torch.float32))
        dist = self._distribution(normalised)
        # Normal.sample takes no generator; this is the same draw with ours.
        noise = torch.randn(dist.mean.shape, generator=generator)
        return ActionSample(dist.mean + dist.stddev * noise, dist, normalised)

    @torch.no_grad()
    def log_prob_and_value(self, sample: ActionSample) -> tuple[np.ndarray, np.ndarray]:
        """(log_probs (N,), values (N,)) of a sample's actions and observations."""
        log_probs = sample.dist.log_prob(sample.actions).sum(-1)
        return log_probs.numpy(), self.critic(sample.normalised_obs).squeeze(-1).numpy()

    def act(self, obs: np.ndarray, generator: torch.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """`sample` and `log_prob_and_value` in one: (actions (N, act_dim), log_probs, values)."""
        sample = self.sample(obs, generator)
        return (sample.actions.numpy(), *self.log_prob_and_value(sample))

    def evaluate(
        self, obs: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(log_prob, entropy, value, mean, std) of `actions` at raw `obs`, with gradients."""
        return self.evaluate_normalised(self.obs_normalizer(obs), actions)

    def evaluate_normalised(
        self, normalised_obs: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(log_prob, entropy, value, mean, std) of `actions` at observations already passed
        through `obs_normalizer`, with gradients (the update normalises its rollout once)."""
        dist = self._distribution(normalised_obs)
        log_prob = dist.log_prob(actions).sum(-1)
        entropy = dist.entropy().sum(-1)
        return log_prob, entropy, self.critic(normalised_obs).squeeze(-1), dist.mean, dist.stddev


def _layer_index(key: str) -> int:
    """'actor_mean.4.weight' -> 4, so layers sort by position, not as strings ('10' < '2')."""
    parts = key.split(".")
    return int(parts[1]) if len(parts) == 3 and parts[1].isdigit() else -1
