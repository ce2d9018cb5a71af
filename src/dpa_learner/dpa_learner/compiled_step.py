"""A minibatch's whole gradient step as one compiled graph: the `compiled` update backend.

The eager update runs, per minibatch, the loss (`PPO.minibatch_loss`), autograd's backward
pass, the gradient clipping and Adam's step, each as its own few dozen small operations.
Here the same four are one function that `torch.compile` turns into one graph:

1. the loss of the policy's (and every term's own) parameters, through
   `torch.func.functional_call`, and its gradient by `torch.func.grad`;
2. each optimiser param group's gradient clipped to `max_grad_norm` on its own, as
   `clip_grad_norm_` does (the policy is one group; Policy Consolidation's hidden policies
   one each);
3. Adam's step of every group from torch's own functional Adam (`torch.optim.adam.adam`),
   on the optimisers' own state, so a checkpoint holds what the eager update's would.

The learning rates go in as tensors, so annealing them compiles nothing anew.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import torch
from torch import nn
from torch.optim.adam import adam

from dpa_learner import update_backend
from dpa_learner.loss_terms import LossTerm, Minibatch
from dpa_learner.policy import ActorCritic

Logged = list[dict[str, torch.Tensor]]


MinibatchLoss = Callable[[Minibatch, list[LossTerm]], tuple[torch.Tensor, Logged]]


class _Loss(nn.Module):
    """The parameters a minibatch's loss depends on (the policy's, then each term's own), as one
    module whose forward is that loss: what `functional_call` swaps the parameters of."""

    def __init__(self, policy: ActorCritic, terms: list[LossTerm], minibatch_loss: MinibatchLoss) -> None:
        super().__init__()
        self.policy = policy
        self.own = nn.ModuleList(t.own_parameters for t in terms if t.own_parameters is not None)
        self._minibatch_loss = minibatch_loss

    def forward(self, batch: Minibatch, terms: list[LossTerm]) -> tuple[torch.Tensor, Logged]:
        return self._minibatch_loss(batch, terms)


class CompiledStep:
    """`minibatch_loss` (PPO's, of the policy and `terms`) with its gradient, clipping and the
    Adam steps of `optimizer` (the policy's) and of each term's own optimiser, as one graph."""

    def __init__(
        self,
        policy: ActorCritic,
        terms: list[LossTerm],
        optimizer: torch.optim.Optimizer,
        max_grad_norm: float,
        minibatch_loss: MinibatchLoss,
    ) -> None:
        self.max_grad_norm = max_grad_norm
        self.loss = _Loss(policy, terms, minibatch_loss)
        self.optimizers = [optimizer, *(t.own_optimizer for t in terms if t.own_optimizer is not None)]
        name_of = {id(p): name for name, p in self.loss.named_parameters()}
        # Every param group's parameters by their names in `self.loss`, optimiser by optimiser.
        self.groups = [[(name_of[id(p)], p) for p in group["params"]] for _, group in self._param_groups()]
        self._step = update_backend.prepare(update_backend.COMPILED, self._eager_step)

    def __call__(self, batch: Minibatch, terms: list[LossTerm]) -> Logged:
        """One gradient step on `batch` with the loss of `terms`; what each of them logged of it."""
        groups = []
        for optimizer, group in self._param_groups():
            _init_state(optimizer)
            state = [optimizer.state[p] for p in group["params"]]
            groups.append(
                _Group(
                    [s["exp_avg"] for s in state],
                    [s["exp_avg_sq"] for s in state],
                    [s["step"] for s in state],
                    torch.tensor(float(group["lr"])),
                )
            )
        # The optimisers' state goes in as arguments (tensors the graph updates in place): a
        # compiled graph checks what it reads off Python objects at every call, which costs.
        return self._step(batch, terms, groups)

    def _eager_step(self, batch: Minibatch, terms: list[LossTerm], groups: list[_Group]) -> Logged:
        params = {name: p.detach() for members in self.groups for name, p in members}

        def loss_of(params: dict[str, torch.Tensor]) -> tuple[torch.Tensor, Logged]:
            return torch.func.functional_call(self.loss, params, (batch, terms))

        grads, logged = torch.func.grad(loss_of, has_aux=True)(params)
        with torch.no_grad():
            for (_, group), members, state in zip(self._param_groups(), self.groups, groups):
                beta1, beta2 = group["betas"]
                adam(
                    [p for _, p in members],
                    _clipped([grads[name] for name, _ in members], self.max_grad_norm),
                    state.exp_avgs,
                    state.exp_avg_sqs,
                    [],
                    state.steps,
                    foreach=False,
                    capturable=False,
                    differentiable=False,
                    fused=None,
                    grad_scale=None,
                    found_inf=None,
                    has_complex=False,
                    amsgrad=False,
                    beta1=beta1,
                    beta2=beta2,
                    lr=state.lr,
                    weight_decay=group["weight_decay"],
                    eps=group["eps"],
                    maximize=False,
                )
        return logged

    def _param_groups(self) -> list[tuple[torch.optim.Optimizer, dict]]:
        return [(opt, group) for opt in self.optimizers for group in opt.param_groups]


class _Group(NamedTuple):
    """One param group's Adam state and learning rate, as the compiled step takes them."""

    exp_avgs: list[torch.Tensor]
    exp_avg_sqs: list[torch.Tensor]
    steps: list[torch.Tensor]
    lr: torch.Tensor


def _init_state(optimizer: torch.optim.Optimizer) -> None:
    """Adam's state of every parameter that has none yet, as Adam's own first step makes it
    (a checkpoint's optimiser state, once loaded, is kept)."""
    for group in optimizer.param_groups:
        for p in group["params"]:
            if not optimizer.state[p]:
                optimizer.state[p].update(
                    step=torch.tensor(0.0, dtype=torch.float32),
                    exp_avg=torch.zeros_like(p, memory_format=torch.preserve_format),
                    exp_avg_sq=torch.zeros_like(p, memory_format=torch.preserve_format),
                )


def _clipped(grads: list[torch.Tensor], max_norm: float) -> list[torch.Tensor]:
    """The gradients scaled to a total norm of at most `max_norm`, as `clip_grad_norm_` scales them."""
    total = torch.nn.utils.get_total_norm(grads)
    scale = (max_norm / (total + 1e-6)).clamp(max=1.0)
    return [g * scale for g in grads]
