"""PPO (clipped surrogate) with the DPA anchor penalty, its loss a sum of parts (`loss_terms`).

The loss of each minibatch is

    -L_CLIP + c_v * L_V - c_e * H + lam * sum over anchors of KL(pi_anchor(.|s) || pi_theta(.|s))

the PPO objective's terms (`loss_terms/ppo_objective.py`) and DPA's anchor
(`loss_terms/anchor_kl.py`); with lam = 0 this is plain PPO. An anchoring method a run
enables adds its own term: Policy Consolidation (`loss_terms/consolidation.py`) adds its
cascade's KL terms, and the clipped surrogate becomes the authors' KL-penalised one.

The observation normaliser is fixed during a rollout and its update and takes in the
rollout's observations at the end of `update`, so the log-probs and values stored at acting
time are exactly what the update recomputes before its first gradient step.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from typing import Any

import torch
from torch import nn

from dpa_learner import update_backend
from dpa_learner.compiled_step import CompiledStep
from dpa_learner.config import PPOConfig
from dpa_learner.loss_terms import (
    METHODS,
    AnchorKL,
    Consolidation,
    LossTerm,
    Minibatch,
    PolicyCascade,
    PolicyOutput,
    PPOObjective,
    Rollout,
)
from dpa_learner.policy import ActorCritic
from dpa_learner.rollout_buffer import RolloutBuffer
from dpa_learner.snapshot import PolicySnapshot
from dpa_msgs_py.records import PPOStats

log = logging.getLogger(__name__)


class PPO:
    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        config: PPOConfig,
        methods: Mapping[str, Any] | None = None,
        task_names: tuple[str, ...] = (),
    ) -> None:
        """`methods`: the config sections of the anchoring methods (METHODS) by name, as
        `method_sections(LearnerConfig)` gives them; those `enabled` add their loss terms."""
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
        self.methods_by_name: dict[str, LossTerm] = {
            name: METHODS[name](self.policy, config, section)
            for name, section in (methods or {}).items()
            if section.enabled
        }
        self.methods: list[LossTerm] = list(self.methods_by_name.values())
        self.objective = PPOObjective(
            config, clip_surrogate=not any(m.replaces_clipping for m in self.methods)
        )
        # Each minibatch's graph is built in this order, and the backward pass sums the
        # gradients that terms share (the policy's mean and std) in the order of their parts:
        # another order gives other last bits (test_update_regression).
        self.terms: list[LossTerm] = [self.objective, *self.methods, AnchorKL(self.policy)]
        # Eager: the minibatch's loss, its backward pass and the optimiser steps op by op below;
        # compiled: all of that as one graph (`CompiledStep`).
        self.update_backend = update_backend.runs(config.update_backend)
        self.compiled_step = (
            CompiledStep(self.policy, self.terms, self.optimizer, config.max_grad_norm, self.minibatch_loss)
            if self.update_backend == update_backend.COMPILED
            else None
        )

    def minibatch_loss(
        self, batch: Minibatch, terms: list[LossTerm]
    ) -> tuple[torch.Tensor, list[dict[str, torch.Tensor]]]:
        """The minibatch's loss, the sum of `terms`' losses, and what each of them logged of it."""
        new = PolicyOutput(*self.policy.evaluate_normalised(batch.obs, batch.actions))
        parts = [term.loss(batch, new) for term in terms]
        losses = [loss for loss, _ in parts]
        return sum(losses[1:], start=losses[0]), [logged for _, logged in parts]

    def _gradient_step(self, batch: Minibatch, terms: list[LossTerm]) -> list[dict[str, torch.Tensor]]:
        """One optimiser step on the minibatch's loss of `terms`; what each of them logged."""
        if self.compiled_step is not None:
            try:
                return self.compiled_step(batch, terms)
            except update_backend.CompileFailed as err:  # before any weight moved: go on eager
                log.warning("%s; the update runs eager from here, with eager's numbers", err)
                self.compiled_step, self.update_backend = None, update_backend.EAGER
        loss, logged = self.minibatch_loss(batch, terms)
        self.optimizer.zero_grad()
        for term in self.terms:
            term.zero_grad()
        loss.backward()
        nn.utils.clip_grad_norm_(self.policy.parameters(), self.config.max_grad_norm)
        self.optimizer.step()
        for term in self.terms:
            term.step(self.config.max_grad_norm)
        return logged

    @property
    def cascade(self) -> PolicyCascade | None:
        """Policy Consolidation's hidden policies (a checkpoint holds them); None without."""
        return next((m.cascade for m in self.methods if isinstance(m, Consolidation)), None)

    def set_progress(self, fraction: float) -> None:
        """With `anneal_lr`, lr = (1 - fraction) * learning_rate; fraction = share of the run done."""
        if self.config.anneal_lr:
            fraction = min(max(fraction, 0.0), 1.0)
            self.optimizer.param_groups[0]["lr"] = lr = (1.0 - fraction) * self.config.learning_rate
            for term in self.terms:
                term.set_learning_rate(lr)

    def snapshot(self) -> PolicySnapshot:
        return PolicySnapshot(self.policy)

    def update(
        self,
        buffer: RolloutBuffer,
        anchors: list[PolicySnapshot],
        lam: float,
        anchor_tasks: list[str] | None = None,
        task: str = "",
    ) -> PPOStats:
        """`update_epochs` passes of minibatch gradient steps over a full rollout with advantages.

        `anchor_tasks` (one per anchor) are the tasks the anchors were good at; a policy that
        sees the task needs them. `task`: the learner's label of the rollout's task (a term that
        keeps per-task state reads it)."""
        if lam < 0:
            raise ValueError(f"lam must be >= 0, got {lam}")
        cfg = self.config
        data = buffer.transitions()
        if len(data) < 2 * cfg.num_minibatches:  # a minibatch of one has no advantage std
            raise ValueError(f"{len(data)} transitions are too few for {cfg.num_minibatches} minibatches")
        # The normaliser is fixed until the end of the update: normalise the rollout once.
        rollout = Rollout(data, self.policy.normalise(data.obs), anchors, lam, anchor_tasks, task)
        for term in self.terms:
            term.prepare(rollout)

        # A term at weight 0 (`LossTerm.applied`) is kept out of the loss that is differentiated,
        # so that the others' numbers are exactly theirs without it (a compiled graph would
        # fuse its arithmetic with theirs); it is still asked what it logs.
        applied = [term for term in self.terms if term.applied]
        measured = [term for term in self.terms if not term.applied and term.measures]
        for _epoch in range(cfg.update_epochs):
            order = torch.randperm(len(data), generator=self.shuffle_generator)
            # num_minibatches near-equal parts (sizes differ by at most one): every sample is used.
            for idx in order.tensor_split(cfg.num_minibatches):
                batch = rollout.minibatch(idx)
                if measured:  # what the terms at weight 0 log, apart from the gradient's arithmetic
                    with torch.no_grad():
                        for term, values in zip(measured, self.minibatch_loss(batch, measured)[1]):
                            term.record(values)
                logged = self._gradient_step(batch, applied)
                for term, values in zip(applied, logged):
                    term.record(values)

        # Each term's stats (a loss's: its mean over all minibatches of all epochs).
        stats = {name: value for term in self.terms for name, value in term.stats(rollout).items()}
        # Only now does the normaliser see this rollout (see the module docstring).
        self.policy.update_normalizer(data.obs)
        return PPOStats(
            **stats,
            learning_rate=float(self.optimizer.param_groups[0]["lr"]),
            explained_variance=_explained_variance(data.values, data.returns),
        )


def _explained_variance(values: torch.Tensor, returns: torch.Tensor) -> float | None:
    """1 - Var(returns - values) / Var(returns): 1 is a perfect critic, <= 0 a useless one."""
    var_returns = returns.var()
    return None if var_returns == 0 else float(1 - (returns - values).var() / var_returns)
