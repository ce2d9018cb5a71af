"""The actor-critic for continuous actions, acting on raw observations.

* the observation normaliser is part of the policy, so a copy of the policy (an anchor)
  carries the statistics its weights were trained with;
* actor and critic are separate MLPs (tanh), orthogonally initialised as in CleanRL:
  gain sqrt(2) for hidden layers, 0.01 for the actor's output (near-zero initial means),
  1.0 for the critic's output;
* the action distribution is a diagonal Normal whose log-std is one learned vector,
  the same for every state;
* with `task_names`, the networks also see the task: a one-hot over those names after the
  state (`with_task`), not normalised (it is no measurement, and a running mean of it would
  move every time the task changes). The names are a buffer of the policy, so a policy
  carries what each slot means.

The layer sizes and task names can be read back off a state dict (`from_state_dict`), so a
weight file needs nothing beside its tensors.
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
        task_names: Sequence[str] = (),
    ) -> None:
        super().__init__()
        self.task_names = tuple(task_names)
        if len(set(self.task_names)) != len(self.task_names) or any(
            not name or "\n" in name for name in self.task_names
        ):
            raise ValueError(f"task names must be distinct, non-empty, one line each, got {task_names}")
        if self.task_names:  # (only then: a task-blind policy's state dict is what it always was)
            self.register_buffer("task_names_utf8", _encode_names(self.task_names))
        # A private generator: the same seed gives the same weights whatever else ran before.
        generator = torch.Generator().manual_seed(seed)
        self.obs_normalizer = ObsNormalizer(obs_dim, obs_clip)
        n_in = obs_dim + len(self.task_names)
        self.actor_mean = _mlp([n_in, *hidden_sizes, act_dim], out_gain=0.01, generator=generator)
        self.critic = _mlp([n_in, *hidden_sizes, 1], out_gain=1.0, generator=generator)
        self.actor_log_std = nn.Parameter(torch.full((act_dim,), float(init_log_std)))

    @classmethod
    def from_state_dict(cls, state: dict[str, torch.Tensor]) -> ActorCritic:
        """A policy with the layer sizes of `state` (an `ActorCritic.state_dict()`) and its values."""
        actor_keys = [k for k in state if k.startswith("actor_mean.") and k.endswith(".weight")]
        linear_weights = [state[k] for k in sorted(actor_keys, key=_layer_index)]
        if not linear_weights or "actor_log_std" not in state:
            raise ValueError("not an ActorCritic state dict: no actor_mean weights or actor_log_std")
        task_names = _decode_names(state["task_names_utf8"]) if "task_names_utf8" in state else ()
        obs_dim = linear_weights[0].shape[1] - len(task_names)
        hidden_sizes = [w.shape[0] for w in linear_weights[:-1]]
        act_dim = linear_weights[-1].shape[0]
        policy = cls(obs_dim, act_dim, hidden_sizes, task_names=task_names)
        policy.load_state_dict(state)  # strict: any missing, extra or mis-shaped tensor raises
        return policy

    def load_state_dict(self, state_dict, strict: bool = True, assign: bool = False):
        """As nn.Module's, refusing a state dict whose task slots mean other tasks (the names
        are a buffer: strict loading alone would take any names of the same length)."""
        names = _decode_names(state_dict["task_names_utf8"]) if "task_names_utf8" in state_dict else ()
        if names and names != self.task_names:
            raise ValueError(
                f"the weights are for the tasks {list(names)}, this policy's are {list(self.task_names)}"
            )
        return super().load_state_dict(state_dict, strict=strict, assign=assign)

    @property
    def obs_dim(self) -> int:
        return self.obs_normalizer.mean.shape[0]

    @property
    def act_dim(self) -> int:
        return self.actor_log_std.shape[0]

    @property
    def input_dim(self) -> int:
        """The width of what the networks take: the state, then the task's one-hot (if any)."""
        return self.obs_dim + len(self.task_names)

    def with_task(self, obs: np.ndarray, task: str) -> np.ndarray:
        """The policy's input for a sim's observations (N, obs_dim) on `task`: the state and
        the task's one-hot; the observations themselves for a task-blind policy."""
        if not self.task_names:
            return obs
        one_hot = np.zeros((*obs.shape[:-1], len(self.task_names)), dtype=obs.dtype)
        one_hot[..., self._slot(task)] = 1.0
        return np.concatenate([obs, one_hot], axis=-1)

    def set_task(self, inputs: torch.Tensor, task: str) -> torch.Tensor:
        """Inputs (..., input_dim), raw or normalised (the one-hot is the same in both), with
        their task's one-hot replaced by `task`'s: the same states, asked about another task."""
        if not self.task_names:
            return inputs
        one_hot = torch.zeros(len(self.task_names), dtype=inputs.dtype)
        one_hot[self._slot(task)] = 1.0
        return torch.cat([inputs[..., : self.obs_dim], one_hot.expand(*inputs.shape[:-1], -1)], dim=-1)

    def _slot(self, task: str) -> int:
        try:
            return self.task_names.index(task)
        except ValueError:
            raise ValueError(f"the policy knows the tasks {list(self.task_names)}, not {task!r}") from None

    def normalise(self, inputs: torch.Tensor) -> torch.Tensor:
        """What the networks see: the state normalised and clipped, the task one-hot as it is."""
        if not self.task_names:
            return self.obs_normalizer(inputs)
        state = self.obs_normalizer(inputs[..., : self.obs_dim])
        return torch.cat([state, inputs[..., self.obs_dim :].to(torch.float32)], dim=-1)

    def update_normalizer(self, inputs: torch.Tensor) -> None:
        """Fold the states of a batch of inputs (..., input_dim) into the normaliser."""
        self.obs_normalizer.update(inputs[..., : self.obs_dim])

    def distribution(self, obs: torch.Tensor) -> Normal:
        """pi(. | obs) for raw inputs (..., input_dim)."""
        return self.normalised_distribution(self.normalise(obs))

    def normalised_distribution(self, normalised_obs: torch.Tensor) -> Normal:
        """pi(. | obs) for inputs already passed through `normalise`."""
        mean = self.actor_mean(normalised_obs)
        # No argument validation: the scale is exp(.) > 0 by construction, and the checks
        # cost more than the tiny networks themselves.
        return Normal(mean, self.actor_log_std.exp().expand_as(mean), validate_args=False)

    def value(self, obs: torch.Tensor) -> torch.Tensor:
        """V(obs) for raw observations, shape (...)."""
        return self.critic(self.normalise(obs)).squeeze(-1)

    @torch.no_grad()
    def sample(self, obs: np.ndarray, generator: torch.Generator) -> ActionSample:
        """Draw one action per env row of `obs` (N, obs_dim): the raw Gaussian samples (clip
        them to the action bounds before stepping the env, and keep the unclipped ones for
        the update). Their log-probs and values come from `log_prob_and_value`, which a
        driver may call after the actions are on their way."""
        normalised = self.normalise(torch.as_tensor(obs, dtype=torch.float32))
        dist = self.normalised_distribution(normalised)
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
        return self.evaluate_normalised(self.normalise(obs), actions)

    def evaluate_normalised(
        self, normalised_obs: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(log_prob, entropy, value, mean, std) of `actions` at observations already passed
        through `normalise`, with gradients (the update normalises its rollout once)."""
        dist = self.normalised_distribution(normalised_obs)
        log_prob = dist.log_prob(actions).sum(-1)
        entropy = dist.entropy().sum(-1)
        return log_prob, entropy, self.critic(normalised_obs).squeeze(-1), dist.mean, dist.stddev


def _encode_names(names: Sequence[str]) -> torch.Tensor:
    """Task names as a tensor (UTF-8 bytes, one name per line): state dicts hold tensors only."""
    return torch.tensor(list("\n".join(names).encode("utf-8")), dtype=torch.uint8)


def _decode_names(encoded: torch.Tensor) -> tuple[str, ...]:
    try:
        return tuple(bytes(encoded.to(torch.uint8).tolist()).decode("utf-8").split("\n"))
    except UnicodeDecodeError as err:
        raise ValueError(f"task_names_utf8 is not UTF-8: {err}") from None


def _layer_index(key: str) -> int:
    """'actor_mean.4.weight' -> 4, so layers sort by position, not as strings ('10' < '2')."""
    parts = key.split(".")
    return int(parts[1]) if len(parts) == 3 and parts[1].isdigit() else -1
