"""DPA's anchor penalty: lambda * sum over the anchors of KL(pi_anchor(.|s) || pi_theta(.|s)).

The anchors the caller passes are all penalised: with `anchor.combine = "last"` the caller
passes only the newest anchor, with "sum" all of them. With lambda = 0 this is plain PPO.
A policy that sees the task (`task_names`) is asked about each anchor's own task: the KL is
taken at the rollout's states with that task's one-hot, so the penalty holds what the policy
does on the old task and leaves what it does on the new one free to learn.
"""

from __future__ import annotations

import torch

from dpa_learner.loss_terms.rollout import Minibatch, PolicyOutput, Rollout
from dpa_learner.loss_terms.term import LossTerm, MinibatchMeans, Stats, TermLoss
from dpa_learner.policy import ActorCritic
from dpa_learner.snapshot import gaussian_kl


class AnchorKL(LossTerm):
    def __init__(self, policy: ActorCritic) -> None:
        self.policy = policy

    def prepare(self, rollout: Rollout) -> None:
        anchors, tasks = rollout.anchors, rollout.anchor_tasks
        sees_task = bool(self.policy.task_names) and bool(anchors)
        if sees_task and (tasks is None or len(tasks) != len(anchors)):
            raise ValueError("a policy that sees the task needs each anchor's task (anchor_tasks)")
        # lambda as a tensor: a compiled loss takes it as an input, not a constant of its graph
        # (lambda changes from update to update under most schedules).
        self.lam, self.num_anchors = torch.tensor(rollout.lam, dtype=torch.float32), len(anchors)
        self.applied, self.measures = rollout.lam > 0 and bool(anchors), bool(anchors)
        self.tasks = tasks if sees_task else None
        # Where each anchor is asked: the rollout's states, on the anchor's own task.
        obs = rollout.data.obs
        self.anchor_obs = [self.policy.set_task(obs, t) for t in tasks] if sees_task else [obs] * len(anchors)
        # The anchors are frozen: their distributions over the rollout are computed once.
        dists = [anchor.distribution(obs) for anchor, obs in zip(anchors, self.anchor_obs)]
        self.anchor_means, self.anchor_stds = [d.mean for d in dists], [d.stddev for d in dists]
        rollout.add_columns("anchor_means", self.anchor_means)
        rollout.add_columns("anchor_stds", self.anchor_stds)
        self.kl_before = self._kl_to_anchors()
        self.means = MinibatchMeans("kl_anchor")

    def loss(self, batch: Minibatch, new: PolicyOutput) -> TermLoss:
        means, stds = batch.columns["anchor_means"], batch.columns["anchor_stds"]
        if self.tasks is not None:  # the policy at these states on each anchor's task, with gradients
            asked = [
                self.policy.normalised_distribution(self.policy.set_task(batch.obs, t)) for t in self.tasks
            ]
            theta = [(d.mean, d.stddev) for d in asked]
        else:
            theta = [(new.mean, new.std)] * len(means)
        kl_anchor = sum(
            (gaussian_kl(m, s, *policy_at) for m, s, policy_at in zip(means, stds, theta)),
            start=torch.zeros(()),
        )
        # logged: the (anchor-summed) penalty the optimiser saw
        return self.lam * kl_anchor, {"kl_anchor": kl_anchor.detach()}

    def stats(self, rollout: Rollout) -> Stats:
        return {
            **(self.means.means() if self.num_anchors else {"kl_anchor": 0.0}),
            "kl_anchor_before": self.kl_before,
            "kl_anchor_after": self._kl_to_anchors(),
            "num_anchors": self.num_anchors,
        }

    @torch.no_grad()
    def _kl_to_anchors(self) -> float:
        """The summed KL(anchor || policy) on the whole rollout, each anchor at its own inputs."""
        dists = [self.policy.distribution(obs) for obs in self.anchor_obs]
        return float(
            sum(
                gaussian_kl(m, s, d.mean, d.stddev)
                for d, m, s in zip(dists, self.anchor_means, self.anchor_stds)
            )
        )
