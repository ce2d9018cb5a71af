"""Policy Consolidation (Kaplanis et al. 2019) as a loss term: its hidden policies and their loss.

The acting policy pi_1 is the first of a cascade pi_1, ..., pi_D. At every update each policy
is held near its own previous self and its neighbours' previous selves ("old": their
distributions over the rollout before the update's first step), with D = depth,
w = omega, b = beta:

    pi_1:             b KL(pi_1 || pi_1,old) + omega_12 KL(pi_1 || pi_2,old)      (beside -A * ratio)
    pi_k, 1 < k < D:  b w^(k-1) KL(pi_k || pi_k,old) + w KL(pi_k || pi_k-1,old) + KL(pi_k || pi_k+1,old)
    pi_D:             b w^(D-1) KL(pi_D || pi_D,old) + w KL(pi_D || pi_D-1,old)

and pi_k steps with the learning rate lr w^-(k-1). The deeper a policy, the slower it moves,
so it remembers the acting policy over longer times, and what it remembers flows back up to
the acting policy. Nothing here knows of tasks or their changes.

As in the authors' code (`full_kl`, `cross_kls = ['new', 'new']`, `var_init = 'equal'`): the
same terms in the same directions, the hidden policies start as copies of the acting one,
and each policy's gradient is clipped on its own. The hidden policies are actors only: they
read the acting policy's normalised observations and are never acted with. One difference:
the critic's loss is this project's PPO's (0.5 c_v times the clipped squared error); theirs
was the plain squared error, unweighted. Everything else of the learner (batching, the
tuned initial std, reward scaling) is the experiment's, as for every other setting.

As a loss term (`Consolidation`), it replaces PPO's clipped surrogate with the authors'
KL-penalised one, -mean(A * ratio): beta KL(pi_1 || pi_1,old) takes the clipping's place.
"""

from __future__ import annotations

import copy

import torch
from torch import nn

from dpa_learner.config import ConsolidationConfig, PPOConfig
from dpa_learner.loss_terms.rollout import Minibatch, PolicyOutput, Rollout
from dpa_learner.loss_terms.term import LossTerm, Stats, TermLoss
from dpa_learner.policy import ActorCritic
from dpa_learner.snapshot import gaussian_kl

# Action distributions over a batch of states: (means, stds), both (..., N, A); with a
# leading policy dimension, (D, N, A), one per policy of the cascade.
Gaussians = tuple[torch.Tensor, torch.Tensor]


class PolicyCascade(nn.Module):
    def __init__(self, acting: ActorCritic, config: ConsolidationConfig, learning_rate: float) -> None:
        super().__init__()
        config.validate()
        self.config = config
        hidden = config.depth - 1
        self.means = nn.ModuleList(copy.deepcopy(acting.actor_mean) for _ in range(hidden))
        self.log_stds = nn.ParameterList(
            nn.Parameter(acting.actor_log_std.detach().clone()) for _ in range(hidden)
        )
        self.optimizer = torch.optim.Adam(
            [
                {"params": self.parameters_of(k), "lr": lr}
                for k, lr in enumerate(self.learning_rates(learning_rate))
            ],
            eps=1e-5,
            fused=True,
        )
        # The weights of each term of the loss, per policy (the module docstring's table).
        d = torch.arange(config.depth, dtype=torch.float32)
        self.own_weights = config.beta * config.omega**d  # KL(pi_k || pi_k,old)
        self.next_weights = torch.ones(hidden)  # KL(pi_k || pi_k+1,old), k < D
        self.next_weights[0] = config.omega_12

    def parameters_of(self, k: int) -> list[nn.Parameter]:
        """The parameters of hidden policy k (0: pi_2, the one next to the acting policy)."""
        return [*self.means[k].parameters(), self.log_stds[k]]

    def learning_rates(self, learning_rate: float) -> list[float]:
        """lr w^-(k-1) for pi_2 ... pi_D (pi_1's is `learning_rate` itself)."""
        return [learning_rate * self.config.omega ** -(k + 1) for k in range(self.config.depth - 1)]

    def set_learning_rate(self, learning_rate: float) -> None:
        """The acting policy's learning rate changed (annealing): the hidden ones keep their ratios."""
        for group, lr in zip(self.optimizer.param_groups, self.learning_rates(learning_rate)):
            group["lr"] = lr

    def distributions(self, normalised_obs: torch.Tensor) -> Gaussians:
        """pi_2 ... pi_D at these states (N, obs_dim), with gradients: (D - 1, N, A) each.

        The hidden policies' layers are stacked and run as one batched matrix product per
        layer: the cascade's cost is its arithmetic, not one small call per policy."""
        x = normalised_obs.expand(len(self.means), *normalised_obs.shape)
        linears = [i for i, layer in enumerate(self.means[0]) if isinstance(layer, nn.Linear)]
        for i in linears:
            weight = torch.stack([m[i].weight for m in self.means])  # (D - 1, out, in)
            bias = torch.stack([m[i].bias for m in self.means])
            x = torch.baddbmm(bias.unsqueeze(1), x, weight.transpose(1, 2))
            if i != linears[-1]:
                x = torch.tanh(x)
        stds = torch.stack(list(self.log_stds)).exp().unsqueeze(1).expand_as(x)
        return x, stds

    def loss(self, acting: Gaussians, hidden: Gaussians, old: Gaussians) -> torch.Tensor:
        """Every consolidation term of the cascade (the module docstring's table), summed:
        `acting` is pi_1 (N, A), `hidden` pi_2 ... pi_D (D - 1, N, A), both with gradients,
        `old` all D before the update (D, N, A)."""
        means = torch.cat([acting[0].unsqueeze(0), hidden[0]])
        stds = torch.cat([acting[1].unsqueeze(0), hidden[1]])
        old_means, old_stds = old
        own = gaussian_kl(means, stds, old_means, old_stds)  # (D,)
        to_previous = gaussian_kl(means[1:], stds[1:], old_means[:-1], old_stds[:-1])  # pi_2 ... pi_D
        to_next = gaussian_kl(means[:-1], stds[:-1], old_means[1:], old_stds[1:])  # pi_1 ... pi_D-1
        return (
            (self.own_weights * own).sum()
            + self.config.omega * to_previous.sum()
            + (self.next_weights * to_next).sum()
        )

    def step(self, max_grad_norm: float) -> None:
        """One optimiser step of every hidden policy, each one's gradient clipped on its own."""
        for k in range(self.config.depth - 1):
            nn.utils.clip_grad_norm_(self.parameters_of(k), max_grad_norm)
        self.optimizer.step()

    def checkpoint_state(self) -> dict:
        return {"policies": self.state_dict(), "optimizer": self.optimizer.state_dict()}

    def load_checkpoint_state(self, state: dict) -> None:
        self.load_state_dict(state["policies"])
        self.optimizer.load_state_dict(state["optimizer"])


class Consolidation(LossTerm):
    """The cascade's terms in the update's loss, and its hidden policies' optimiser steps."""

    replaces_clipping = True

    def __init__(self, policy: ActorCritic, ppo: PPOConfig, config: ConsolidationConfig) -> None:
        self.policy = policy
        self.cascade = PolicyCascade(policy, config, ppo.learning_rate)
        # each hidden policy is a param group of its own, clipped on its own (`PolicyCascade.step`)
        self.own_parameters, self.own_optimizer = self.cascade, self.cascade.optimizer

    def prepare(self, rollout: Rollout) -> None:
        old = self._distributions(rollout)  # every policy before the first step, pi_1 first
        rollout.add_columns("cascade_old_means", [m for m, _ in old])
        rollout.add_columns("cascade_old_stds", [s for _, s in old])

    def loss(self, batch: Minibatch, new: PolicyOutput) -> TermLoss:
        old = (
            torch.stack(batch.columns["cascade_old_means"]),
            torch.stack(batch.columns["cascade_old_stds"]),
        )
        return self.cascade.loss((new.mean, new.std), self.cascade.distributions(batch.obs), old), {}

    def stats(self, rollout: Rollout) -> Stats:
        """kl_hidden: KL(pi_1 || pi_2) on the rollout, how far the acting policy is from its memory."""
        acting, first_hidden, *_ = self._distributions(rollout)
        return {"kl_hidden": float(gaussian_kl(*acting, *first_hidden))}

    def zero_grad(self) -> None:
        self.cascade.optimizer.zero_grad()

    def step(self, max_grad_norm: float) -> None:
        self.cascade.step(max_grad_norm)

    def set_learning_rate(self, learning_rate: float) -> None:
        self.cascade.set_learning_rate(learning_rate)

    @torch.no_grad()
    def _distributions(self, rollout: Rollout) -> list[Gaussians]:
        """Each cascade policy's (means, stds) over the rollout, pi_1 first."""
        acting = self.policy.distribution(rollout.data.obs)
        hidden_means, hidden_stds = self.cascade.distributions(rollout.normalised_obs)
        return [(acting.mean, acting.stddev), *zip(hidden_means, hidden_stds)]
