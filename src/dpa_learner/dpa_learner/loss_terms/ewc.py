"""Online EWC (Kirkpatrick et al. 2017; Schwarz et al. 2018) as a loss term, a baseline.

At each task change, the policy's weights theta* (the end of the task it leaves) become the
centre of the penalty, and the diagonal Fisher information of the policy on that task's last
rollout joins a running sum,

    F <- gamma F + F_task,    F_task,i = mean over states s of (d/dtheta_i log pi(a|s))^2,

with a ~ pi(.|s) drawn from the policy (the Fisher of the policy, not of the actions taken);
every update after that pays

    lam / 2 * sum_i F_i (theta_i - theta*_i)^2.

Online EWC keeps one centre and one Fisher, not one per task. It weighs the actor's weights
(and its log-std); with `value`, the critic's too, with the Fisher of a unit-variance Gaussian
around V (mean of (dV/dtheta_i)^2). The term sees a task change as a rollout of another task
than the last one's; the Fisher is taken at the last rollout of the task left, which the term
keeps (and a checkpoint holds), at the weights the new task's first update starts from.
"""

from __future__ import annotations

import torch
from torch import nn

from dpa_learner.config import EWCConfig, PPOConfig
from dpa_learner.loss_terms.rollout import Minibatch, PolicyOutput, Rollout
from dpa_learner.loss_terms.term import LossTerm, MinibatchMeans, Stats, TermLoss
from dpa_learner.policy import ActorCritic


class _Scores(nn.Module):
    """Per state, log pi(a|s) and V(s) of the policy, as functions of its parameters."""

    def __init__(self, policy: ActorCritic) -> None:
        super().__init__()
        self.policy = policy

    def forward(
        self, normalised_obs: torch.Tensor, actions: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        dist = self.policy.normalised_distribution(normalised_obs)
        return dist.log_prob(actions).sum(-1), self.policy.critic(normalised_obs).squeeze(-1)


class EWC(LossTerm):
    def __init__(self, policy: ActorCritic, ppo: PPOConfig, config: EWCConfig) -> None:
        config.validate()
        self.policy, self.config = policy, config
        prefixes = ("actor_mean.", "actor_log_std", *(("critic.",) if config.value else ()))
        self.names = [n for n, _ in policy.named_parameters() if n.startswith(prefixes)]
        # Its own generator: the Fisher's action draws depend on the seed only.
        self.generator = torch.Generator().manual_seed(ppo.seed + 1)
        self.fisher: dict[str, torch.Tensor] = {}
        self.centre: dict[str, torch.Tensor] = {}
        self.last_inputs: torch.Tensor | None = None  # the last rollout's raw inputs, and its task
        self.last_task = ""
        self.tasks_consolidated = 0

    def prepare(self, rollout: Rollout) -> None:
        if self.last_inputs is not None and self.last_task and rollout.task != self.last_task:
            self._consolidate(self.last_inputs)
        self.last_inputs, self.last_task = rollout.data.obs.clone(), rollout.task
        self.lam = torch.tensor(self.config.lam, dtype=torch.float32)
        self.applied, self.measures = self.config.lam > 0 and bool(self.fisher), bool(self.fisher)
        self.means = MinibatchMeans("ewc_penalty")

    def loss(self, batch: Minibatch, new: PolicyOutput) -> TermLoss:
        params = dict(self.policy.named_parameters())
        penalty = sum(
            ((self.fisher[n] * (params[n] - self.centre[n]).square()).sum() for n in self.names),
            start=torch.zeros(()),
        )
        return 0.5 * self.lam * penalty, {"ewc_penalty": penalty.detach()}

    def stats(self, rollout: Rollout) -> Stats:
        return self.means.means() if self.fisher else {"ewc_penalty": None}

    @torch.no_grad()
    def _consolidate(self, inputs: torch.Tensor) -> None:
        """The weights now become the centre; the Fisher at `inputs` joins the running one."""
        task_fisher = self._fisher_at(inputs)
        for n in self.names:
            old = self.fisher.get(n)
            self.fisher[n] = task_fisher[n] if old is None else self.config.decay * old + task_fisher[n]
            self.centre[n] = self.policy.get_parameter(n).detach().clone()
        self.tasks_consolidated += 1

    def _fisher_at(self, inputs: torch.Tensor) -> dict[str, torch.Tensor]:
        normalised = self.policy.normalise(inputs)
        dist = self.policy.normalised_distribution(normalised)
        actions = dist.mean + dist.stddev * torch.randn(dist.mean.shape, generator=self.generator)
        scores = _Scores(self.policy)
        params = {f"policy.{n}": p.detach() for n, p in self.policy.named_parameters()}

        def per_state(params, x, a, which):  # the gradient of one state's log-prob (0) or value (1)
            return torch.func.functional_call(scores, params, (x.unsqueeze(0), a.unsqueeze(0)))[which].sum()

        fisher = {}
        for which, prefix in ((0, "actor"), (1, "critic")):
            grads = torch.func.vmap(torch.func.grad(per_state), in_dims=(None, 0, 0, None))(
                params, normalised, actions, which
            )
            fisher.update(
                {n: grads[f"policy.{n}"].square().mean(0) for n in self.names if n.startswith(prefix)}
            )
        return fisher

    def checkpoint_state(self) -> dict:
        return {
            "fisher": dict(self.fisher),
            "centre": dict(self.centre),
            "last_inputs": self.last_inputs,
            "last_task": self.last_task,
            "generator": self.generator.get_state(),
            "tasks_consolidated": self.tasks_consolidated,
        }

    def load_checkpoint_state(self, state: dict) -> None:
        self.fisher, self.centre = dict(state["fisher"]), dict(state["centre"])
        self.last_inputs, self.last_task = state["last_inputs"], state["last_task"]
        self.generator.set_state(state["generator"])
        self.tasks_consolidated = int(state["tasks_consolidated"])
