"""PPO (clipped surrogate) with the DPA anchor penalty.

The loss of each minibatch is

    -L_CLIP + c_v * L_V - c_e * H + lam * sum over anchors of KL(pi_anchor(.|s) || pi_theta(.|s))

The anchors the caller passes are all penalised: with `anchor.combine = "last"` the caller
passes only the newest anchor, with "sum" all of them. With lam = 0 this is plain PPO.
A policy that sees the task (`task_names`) is asked about each anchor's own task: the KL is
taken at the rollout's states with that task's one-hot, so the penalty holds what the policy
does on the old task and leaves what it does on the new one free to learn.

With a consolidation cascade (Policy Consolidation, `policy_cascade.py`) the clipped
surrogate -L_CLIP becomes the authors' KL-penalised one, -mean(A * ratio), and the cascade's
KL terms join the loss: beta KL(pi_theta || pi_theta,old) takes the clipping's place.

The observation normaliser is fixed during a rollout and its update and takes in the
rollout's observations at the end of `update`, so the log-probs and values stored at acting
time are exactly what the update recomputes before its first gradient step.
"""

from __future__ import annotations

import torch
from torch import nn

from dpa_learner.config import ConsolidationConfig, PPOConfig
from dpa_learner.policy import ActorCritic
from dpa_learner.policy_cascade import PolicyCascade
from dpa_learner.rollout_buffer import RolloutBuffer
from dpa_learner.snapshot import PolicySnapshot, gaussian_kl
from dpa_msgs_py.records import PPOStats

# The loss terms reported per update (each the mean over all its minibatches).
STAT_TERMS = ("policy_loss", "value_loss", "entropy", "kl_anchor", "approx_kl", "clip_fraction")


class PPO:
    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: PPOConfig,
        consolidation: ConsolidationConfig | None = None,
        task_names: tuple[str, ...] = (),
    ) -> None:
        config.validate()
        self.config = config
        self.policy = ActorCritic(
            obs_dim,
            act_dim,
            [config.hidden_size] * config.hidden_layers,
            init_log_std=config.init_log_std,
            obs_clip=config.obs_clip,
            seed=config.seed,
            task_names=task_names,
        )
        # eps 1e-5 as in CleanRL (PyTorch's default is 1e-8).
        # fused: one kernel per step for all tensors (the default per-tensor loop was a third
        # of the update time for these small nets on a CPU; fused is another ~10 % faster
        # than foreach here).
        self.optimizer = torch.optim.Adam(
            self.policy.parameters(), lr=config.learning_rate, eps=1e-5, fused=True
        )
        # Its own generator: the shuffles depend on the seed only.
        self.shuffle_generator = torch.Generator().manual_seed(config.seed)
        self.cascade = (
            PolicyCascade(self.policy, consolidation, config.learning_rate)
            if consolidation is not None and consolidation.enabled
            else None
        )

    def set_progress(self, fraction: float) -> None:
        """With `anneal_lr`, lr = (1 - fraction) * learning_rate; fraction = share of the run done."""
        if self.config.anneal_lr:
            fraction = min(max(fraction, 0.0), 1.0)
            self.optimizer.param_groups[0]["lr"] = lr = (1.0 - fraction) * self.config.learning_rate
            if self.cascade is not None:
                self.cascade.set_learning_rate(lr)

    def snapshot(self) -> PolicySnapshot:
        return PolicySnapshot(self.policy)

    def update(
        self,
        buffer: RolloutBuffer,
        anchors: list[PolicySnapshot],
        lam: float,
        anchor_tasks: list[str] | None = None,
    ) -> PPOStats:
        """`update_epochs` passes of minibatch gradient steps over a full rollout with advantages.

        `anchor_tasks` (one per anchor) are the tasks the anchors were good at; a policy that
        sees the task needs them."""
        if lam < 0:
            raise ValueError(f"lam must be >= 0, got {lam}")
        cfg = self.config
        data = buffer.transitions()
        n = len(data)
        if n < 2 * cfg.num_minibatches:  # a minibatch of one has no advantage std
            raise ValueError(f"{n} transitions are too few for {cfg.num_minibatches} minibatches")
        sees_task = bool(self.policy.task_names) and bool(anchors)
        if sees_task and (anchor_tasks is None or len(anchor_tasks) != len(anchors)):
            raise ValueError("a policy that sees the task needs each anchor's task (anchor_tasks)")

        # Where each anchor is asked: the rollout's states, on the anchor's own task.
        anchor_obs = (
            [self.policy.set_task(data.obs, t) for t in anchor_tasks]
            if sees_task
            else [data.obs] * len(anchors)
        )
        # The anchors are frozen: their distributions over the rollout are computed once.
        anchor_dists = [anchor.distribution(obs) for anchor, obs in zip(anchors, anchor_obs)]
        anchor_means = [d.mean for d in anchor_dists]
        anchor_stds = [d.stddev for d in anchor_dists]
        kl_anchor_before = self._kl_to_anchors(anchor_obs, anchor_means, anchor_stds)
        # The normaliser is fixed until the end of the update: normalise the rollout once.
        normalised_obs = self.policy.normalise(data.obs)
        # With a cascade: every policy's distribution before the first step, pi_1 first.
        old = self._cascade_distributions(data.obs, normalised_obs)

        # Every per-sample tensor side by side in one table: a minibatch is one gather, and its
        # fields are contiguous copies of its columns (strided views gave other last bits).
        fields = [normalised_obs, data.actions, data.log_probs, data.advantages, data.returns, data.values]
        fields += anchor_means + anchor_stds + [m for m, _ in old] + [s for _, s in old]
        table, columns = _side_by_side(fields)
        num_anchor_parts = 2 * len(anchors)

        terms: dict[str, list[torch.Tensor]] = {name: [] for name in STAT_TERMS}
        for _epoch in range(cfg.update_epochs):
            order = torch.randperm(n, generator=self.shuffle_generator)
            # num_minibatches near-equal parts (sizes differ by at most one): every sample is used.
            for idx in order.tensor_split(cfg.num_minibatches):
                rows = table[idx]
                obs, actions, old_log_probs, advantages, returns, old_values, *extra = (
                    rows[:, c].contiguous() for c in columns
                )
                anchor_parts, old_parts = extra[:num_anchor_parts], extra[num_anchor_parts:]
                log_prob, entropy, value, mean, std = self.policy.evaluate_normalised(obs, actions)
                log_ratio = log_prob - old_log_probs
                ratio = log_ratio.exp()
                with torch.no_grad():
                    # The low-variance estimator of KL(old || new) (Schulman's "k3").
                    approx_kl = ((ratio - 1) - log_ratio).mean()
                    clip_fraction = ((ratio - 1.0).abs() > cfg.clip_coef).float().mean()

                if cfg.norm_adv:
                    advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)

                if self.cascade is None:
                    # Clipped surrogate: the pessimistic one of the two objectives.
                    policy_loss = torch.max(
                        -advantages * ratio,
                        -advantages * ratio.clamp(1 - cfg.clip_coef, 1 + cfg.clip_coef),
                    ).mean()
                    consolidation = torch.zeros(())
                else:
                    policy_loss = (-advantages * ratio).mean()
                    depth = len(old_parts) // 2  # the old means, then the old stds
                    old_dists = (torch.stack(old_parts[:depth]), torch.stack(old_parts[depth:]))
                    consolidation = self.cascade.loss((mean, std), self.cascade.distributions(obs), old_dists)

                if cfg.clip_value_loss:
                    value_clipped = old_values + (value - old_values).clamp(-cfg.clip_coef, cfg.clip_coef)
                    value_loss = (
                        0.5 * torch.max((value - returns).square(), (value_clipped - returns).square()).mean()
                    )
                else:
                    value_loss = 0.5 * (value - returns).square().mean()

                entropy_mean = entropy.mean()
                half = len(anchor_parts) // 2  # the anchors' means, then their stds
                if sees_task:  # the policy at these states on each anchor's task, with gradients
                    asked = [
                        self.policy.normalised_distribution(self.policy.set_task(obs, t))
                        for t in anchor_tasks
                    ]
                    theta = [(d.mean, d.stddev) for d in asked]
                else:
                    theta = [(mean, std)] * half
                kl_anchor = sum(
                    (
                        gaussian_kl(m, s, *policy_at)
                        for m, s, policy_at in zip(anchor_parts[:half], anchor_parts[half:], theta)
                    ),
                    start=torch.zeros(()),
                )

                loss = (
                    policy_loss
                    + cfg.vf_coef * value_loss
                    - cfg.ent_coef * entropy_mean
                    + lam * kl_anchor
                    + consolidation
                )

                self.optimizer.zero_grad()
                if self.cascade is not None:
                    self.cascade.optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(self.policy.parameters(), cfg.max_grad_norm)
                self.optimizer.step()
                if self.cascade is not None:
                    self.cascade.step(cfg.max_grad_norm)

                for name, term in zip(
                    STAT_TERMS, (policy_loss, value_loss, entropy_mean, kl_anchor, approx_kl, clip_fraction)
                ):
                    terms[name].append(term.detach())

        kl_anchor_after = self._kl_to_anchors(anchor_obs, anchor_means, anchor_stds)
        kl_hidden = None
        if self.cascade is not None:
            acting, first_hidden, *_ = self._cascade_distributions(data.obs, normalised_obs)
            kl_hidden = float(gaussian_kl(*acting, *first_hidden))
        # Only now does the normaliser see this rollout (see the module docstring).
        self.policy.update_normalizer(data.obs)

        # Every loss term is the mean over all minibatches of all epochs; in particular
        # kl_anchor is the (anchor-summed) penalty the optimiser saw, averaged over minibatches.
        means = {name: torch.stack(values).double().mean().item() for name, values in terms.items()}
        return PPOStats(
            **means,
            kl_anchor_before=kl_anchor_before,
            kl_anchor_after=kl_anchor_after,
            num_anchors=len(anchors),
            learning_rate=float(self.optimizer.param_groups[0]["lr"]),
            explained_variance=_explained_variance(data.values, data.returns),
            kl_hidden=kl_hidden,
        )

    @torch.no_grad()
    def _cascade_distributions(
        self, obs: torch.Tensor, normalised_obs: torch.Tensor
    ) -> list[tuple[torch.Tensor, torch.Tensor]]:
        """Each cascade policy's (means, stds) over the rollout, pi_1 first; [] without a cascade."""
        if self.cascade is None:
            return []
        acting = self.policy.distribution(obs)
        hidden_means, hidden_stds = self.cascade.distributions(normalised_obs)
        return [(acting.mean, acting.stddev), *zip(hidden_means, hidden_stds)]

    @torch.no_grad()
    def _kl_to_anchors(
        self,
        anchor_obs: list[torch.Tensor],
        anchor_means: list[torch.Tensor],
        anchor_stds: list[torch.Tensor],
    ) -> float:
        """The summed KL(anchor || policy), each anchor at its own inputs (`anchor_obs`)."""
        dists = [self.policy.distribution(obs) for obs in anchor_obs]
        return float(
            sum(gaussian_kl(m, s, d.mean, d.stddev) for d, m, s in zip(dists, anchor_means, anchor_stds))
        )


def _side_by_side(fields: list[torch.Tensor]) -> tuple[torch.Tensor, list[slice | int]]:
    """(N, ...) tensors as one (N, C) table, and where each lies in it (a slice of columns for
    a 2-D field, a column index for a 1-D one, so that `table[:, c]` has the field's shape)."""
    columns: list[slice | int] = []
    start = 0
    for f in fields:
        width = f.shape[1] if f.dim() == 2 else 1
        columns.append(slice(start, start + width) if f.dim() == 2 else start)
        start += width
    return torch.cat([f if f.dim() == 2 else f.unsqueeze(1) for f in fields], dim=1), columns


def _explained_variance(values: torch.Tensor, returns: torch.Tensor) -> float | None:
    """1 - Var(returns - values) / Var(returns): 1 is a perfect critic, <= 0 a useless one."""
    var_returns = returns.var()
    return None if var_returns == 0 else float(1 - (returns - values).var() / var_returns)
