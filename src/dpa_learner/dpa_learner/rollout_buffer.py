"""T steps x N envs of transitions, and their GAE advantages and returns.

Row t holds what happened when the envs acted on `obs[t]`: the action, its log-prob and
V(obs[t]) at acting time, the reward, and how the transition ended:

* terminated: the episode really ended; nothing follows, so no bootstrap;
* truncated:  the episode was cut (time limit, task switch); it would have gone on, so the
  rest is estimated by V(final_obs), the value of the state it was cut in. The env has
  already reset, so obs[t + 1] belongs to a new episode and must not be used.

Observations are stored raw: the live policy and each anchor normalise them their own way.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class Transitions:
    """A rollout flattened to T * N rows, ready for minibatches."""

    obs: torch.Tensor
    actions: torch.Tensor
    log_probs: torch.Tensor
    values: torch.Tensor
    advantages: torch.Tensor
    returns: torch.Tensor

    def __len__(self) -> int:
        return self.obs.shape[0]


class RolloutBuffer:
    def __init__(self, num_steps: int, num_envs: int, obs_dim: int, act_dim: int) -> None:
        self.num_steps, self.num_envs = num_steps, num_envs
        shape = (num_steps, num_envs)
        self.obs = torch.zeros(shape + (obs_dim,))
        self.actions = torch.zeros(shape + (act_dim,))
        self.log_probs = torch.zeros(shape)
        self.values = torch.zeros(shape)
        self.rewards = torch.zeros(shape)
        self.terminated = torch.zeros(shape, dtype=torch.bool)
        self.truncated = torch.zeros(shape, dtype=torch.bool)
        self.final_values = torch.zeros(shape)  # V(final_obs); only read where truncated
        self.advantages = torch.zeros(shape)
        self.returns = torch.zeros(shape)
        self.step = 0

    @property
    def full(self) -> bool:
        return self.step == self.num_steps

    def clear(self) -> None:
        self.step = 0

    def add(
        self,
        obs: np.ndarray,
        actions: np.ndarray,
        log_probs: np.ndarray,
        values: np.ndarray,
        rewards: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        final_values: np.ndarray,
    ) -> None:
        """Store one step of all N envs (each argument has N rows)."""
        if self.full:
            raise IndexError(
                f"rollout buffer is full ({self.num_steps} steps); compute_advantages, then clear"
            )
        t = self.step
        self.obs[t] = torch.as_tensor(obs, dtype=torch.float32)
        self.actions[t] = torch.as_tensor(actions, dtype=torch.float32)
        self.log_probs[t] = torch.as_tensor(log_probs, dtype=torch.float32)
        self.values[t] = torch.as_tensor(values, dtype=torch.float32)
        self.rewards[t] = torch.as_tensor(rewards, dtype=torch.float32)
        self.terminated[t] = torch.as_tensor(terminated, dtype=torch.bool)
        self.truncated[t] = torch.as_tensor(truncated, dtype=torch.bool)
        self.final_values[t] = torch.as_tensor(final_values, dtype=torch.float32)
        self.step += 1

    def compute_advantages(self, last_values: np.ndarray, gamma: float, gae_lambda: float) -> None:
        """GAE(gamma, lambda); `last_values` = V(obs) of the observations after the last row."""
        if not self.full:
            raise ValueError(f"rollout has {self.step} of {self.num_steps} steps")
        next_values = torch.as_tensor(last_values, dtype=torch.float32)
        advantage = torch.zeros(self.num_envs)
        for t in reversed(range(self.num_steps)):
            if t < self.num_steps - 1:
                next_values = self.values[t + 1]
            # What the episode is worth after step t: V(next obs) if it goes on, V(final obs)
            # if it was cut, nothing if it terminated.
            after = torch.where(self.truncated[t], self.final_values[t], next_values)
            after = torch.where(self.terminated[t], torch.zeros_like(after), after)
            delta = self.rewards[t] + gamma * after - self.values[t]
            # Any episode end stops the trace: the next row is another episode.
            goes_on = ~(self.terminated[t] | self.truncated[t])
            advantage = delta + gamma * gae_lambda * goes_on * advantage
            self.advantages[t] = advantage
        self.returns = self.advantages + self.values

    def transitions(self) -> Transitions:
        def flat(x: torch.Tensor) -> torch.Tensor:
            return x.reshape((-1,) + x.shape[2:])

        return Transitions(
            obs=flat(self.obs),
            actions=flat(self.actions),
            log_probs=flat(self.log_probs),
            values=flat(self.values),
            advantages=flat(self.advantages),
            returns=flat(self.returns),
        )
