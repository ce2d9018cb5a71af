"""The shape of a loss term, one part of the PPO update's loss."""

from __future__ import annotations

import torch
from torch import nn

from dpa_learner.loss_terms.rollout import Minibatch, PolicyOutput, Rollout

Stats = dict[str, float | int | None]  # PPOStats fields, by name
# A term's share of a minibatch's loss (with gradients), and the values it logs of that
# minibatch (detached, by stat name): what a compiled loss hands back to be recorded.
TermLoss = tuple[torch.Tensor, dict[str, torch.Tensor]]


class LossTerm:
    """A part of the update's loss. Per update, `prepare` once (what the term needs from the
    rollout, computed before the first gradient step), then `loss` per minibatch and `record`
    of what it logged, then `stats` (after the last step, before the normaliser takes in the
    rollout). `loss` changes nothing (a compiled update traces it into a graph): what it logs
    it returns, and `record` keeps it."""

    # True: PPO's clipped surrogate gives way to the plain one, -mean(A * ratio) (the term
    # holds the policy near its old self in its own way).
    replaces_clipping = False
    # Set in `prepare`, for this update. applied False: the term is at weight 0, kept out of the
    # gradient (`PPO.update`); measures False as well: it has nothing to log either (no anchor,
    # no Fisher yet), and is not asked at all.
    applied = True
    measures = True

    def prepare(self, rollout: Rollout) -> None:
        """Once per update, before the first gradient step."""

    # Each minibatch's logged values, their means are the term's stats (None: it logs none).
    means: MinibatchMeans | None = None

    def loss(self, batch: Minibatch, new: PolicyOutput) -> TermLoss:
        """This term's share of the minibatch's loss, with gradients (`new`: the policy at it),
        and the values it logs of the minibatch."""
        raise NotImplementedError

    def record(self, logged: dict[str, torch.Tensor]) -> None:
        """Keep what `loss` logged of a minibatch."""
        if self.means is not None:
            self.means.add(**logged)

    def stats(self, rollout: Rollout) -> Stats:
        """The PPOStats fields this term owns, after the update's last step."""
        return {}

    # A term with parameters of its own (beside the policy's): the module that holds them and
    # the optimiser that steps them, each of whose param groups is clipped on its own. The
    # eager update calls `zero_grad` and `step` below; the compiled one (`CompiledStep`) steps
    # them in its graph.
    own_parameters: nn.Module | None = None
    own_optimizer: torch.optim.Optimizer | None = None

    def zero_grad(self) -> None:
        """Before each minibatch's backward pass."""

    def step(self, max_grad_norm: float) -> None:
        """After each minibatch's backward pass, beside the policy's optimiser step."""

    def set_learning_rate(self, learning_rate: float) -> None:
        """The policy's learning rate changed (annealing)."""

    # A term with state of its own across updates (beyond parameters) hands it to the checkpoint.
    def checkpoint_state(self) -> dict | None:
        """What a resume needs of this term (tensors and plain data), None: nothing."""
        return None

    def load_checkpoint_state(self, state: dict) -> None:
        """Take back what `checkpoint_state` gave."""


class MinibatchMeans:
    """Per-minibatch values of some stats, and each one's mean over the whole update."""

    def __init__(self, *names: str) -> None:
        self.values: dict[str, list[torch.Tensor]] = {name: [] for name in names}

    def add(self, **values: torch.Tensor) -> None:
        for name, value in values.items():
            self.values[name].append(value.detach())

    def means(self) -> dict[str, float]:
        return {name: torch.stack(values).double().mean().item() for name, values in self.values.items()}
