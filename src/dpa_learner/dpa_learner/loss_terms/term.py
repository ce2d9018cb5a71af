"""The shape of a loss term, one part of the PPO update's loss."""

from __future__ import annotations

import torch

from dpa_learner.loss_terms.rollout import Minibatch, PolicyOutput, Rollout

Stats = dict[str, float | int | None]  # PPOStats fields, by name


class LossTerm:
    """A part of the update's loss. Per update, `prepare` once (what the term needs from the
    rollout, computed before the first gradient step), then `loss` per minibatch, then
    `stats` (after the last step, before the normaliser takes in the rollout)."""

    # True: PPO's clipped surrogate gives way to the plain one, -mean(A * ratio) (the term
    # holds the policy near its old self in its own way).
    replaces_clipping = False

    def prepare(self, rollout: Rollout) -> None:
        """Once per update, before the first gradient step."""

    def loss(self, batch: Minibatch, new: PolicyOutput) -> torch.Tensor:
        """This term's share of the minibatch's loss, with gradients (`new`: the policy at it)."""
        raise NotImplementedError

    def stats(self, rollout: Rollout) -> Stats:
        """The PPOStats fields this term owns, after the update's last step."""
        return {}

    # A term with parameters of its own (beside the policy's) steps them itself.
    def zero_grad(self) -> None:
        """Before each minibatch's backward pass."""

    def step(self, max_grad_norm: float) -> None:
        """After each minibatch's backward pass, beside the policy's optimiser step."""

    def set_learning_rate(self, learning_rate: float) -> None:
        """The policy's learning rate changed (annealing)."""


class MinibatchMeans:
    """Per-minibatch values of some stats, and each one's mean over the whole update."""

    def __init__(self, *names: str) -> None:
        self.values: dict[str, list[torch.Tensor]] = {name: [] for name in names}

    def add(self, **values: torch.Tensor) -> None:
        for name, value in values.items():
            self.values[name].append(value.detach())

    def means(self) -> dict[str, float]:
        return {name: torch.stack(values).double().mean().item() for name, values in self.values.items()}
