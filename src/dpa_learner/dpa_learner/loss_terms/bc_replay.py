"""Behaviour-cloning replay (after CLEAR, Rolnick et al. 2019) as a loss term, a baseline.

DPA's anchor penalty takes KL(pi_anchor || pi_theta) at the states of the task being learnt.
A replay method takes it at stored states of the anchor's own task, where forgetting shows:

    lam * sum over anchors a of mean over replayed states s of task(a) of KL(pi_a(.|s) || pi_theta(.|s)).

The states come from a reservoir (Vitter's algorithm R over every state trained on, each
labelled with the task of its rollout), so every state seen has had the same chance to stay,
whatever its age. The anchors are the run's (the learner's choice, as for DPA: with
`anchor.combine = "last"` the task left last), so the two methods differ in where the KL is
taken and in nothing else. Each update draws, per anchor and per rollout sample, one stored
state of the anchor's task (with replacement, from the term's own generator): they ride in
the rollout's table, so every minibatch replays as many states as it has samples.

A rollout that straddles a task switch is labelled with the task the learner trains at its
update (the new one): its few states of the old task are kept under the new task's name.
"""

from __future__ import annotations

import torch

from dpa_learner.config import BCReplayConfig, PPOConfig
from dpa_learner.loss_terms.rollout import Minibatch, PolicyOutput, Rollout
from dpa_learner.loss_terms.term import LossTerm, MinibatchMeans, Stats, TermLoss
from dpa_learner.policy import ActorCritic
from dpa_learner.snapshot import gaussian_kl


class StateReservoir:
    """A uniform sample of at most `size` of the states added, each with its task."""

    def __init__(self, size: int, width: int, seed: int) -> None:
        self.size = size
        self.states = torch.zeros(0, width)
        self.tasks: list[str] = []
        self.seen = 0
        self.generator = torch.Generator().manual_seed(seed)

    def add(self, states: torch.Tensor, task: str) -> None:
        room = min(self.size - len(self.tasks), len(states))
        if room > 0:
            self.states = torch.cat([self.states, states[:room]])
            self.tasks += [task] * room
        rest = states[room:]
        seen = self.seen + room
        # Algorithm R: the k-th state (from 0) takes a slot uniform in [0, k] if that is < size.
        slots = (
            torch.rand(len(rest), generator=self.generator, dtype=torch.float64)
            * (torch.arange(len(rest), dtype=torch.float64) + seen + 1)
        ).long()
        for i in torch.nonzero(slots < self.size).flatten().tolist():  # in order: a later one wins
            self.states[slots[i]] = rest[i]
            self.tasks[slots[i]] = task
        self.seen = seen + len(rest)

    def of(self, task: str) -> torch.Tensor:
        return self.states[[i for i, t in enumerate(self.tasks) if t == task]]

    def state_dict(self) -> dict:
        return {
            "states": self.states,
            "tasks": list(self.tasks),
            "seen": self.seen,
            "rng": self.generator.get_state(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.states, self.tasks, self.seen = state["states"], list(state["tasks"]), int(state["seen"])
        self.generator.set_state(state["rng"])


class BCReplay(LossTerm):
    def __init__(self, policy: ActorCritic, ppo: PPOConfig, config: BCReplayConfig) -> None:
        config.validate()
        self.policy, self.config = policy, config
        self.reservoir = StateReservoir(config.buffer_size, policy.input_dim, seed=ppo.seed + 2)
        self.draws = torch.Generator().manual_seed(ppo.seed + 3)

    def prepare(self, rollout: Rollout) -> None:
        # The states each anchor is asked at, and its distributions there (frozen, computed once).
        self.replayed: list[str] = []  # the anchors' tasks that have states to replay
        means, stds, inputs = [], [], []
        for anchor, task in zip(rollout.anchors, rollout.anchor_tasks or [""] * len(rollout.anchors)):
            stored = self.reservoir.of(task)
            if not len(stored):
                continue
            picked = stored[torch.randint(len(stored), (len(rollout),), generator=self.draws)]
            dist = anchor.distribution(picked)
            means.append(dist.mean)
            stds.append(dist.stddev)
            inputs.append(self.policy.normalise(picked))  # the normaliser is fixed until the update ends
            self.replayed.append(task)
        if self.replayed:
            rollout.add_columns("replay_inputs", inputs)
            rollout.add_columns("replay_means", means)
            rollout.add_columns("replay_stds", stds)
        # This rollout's states join the reservoir after they have been replayed against.
        self.reservoir.add(rollout.data.obs, rollout.task)
        self.lam = torch.tensor(self.config.lam, dtype=torch.float32)
        self.applied, self.measures = self.config.lam > 0 and bool(self.replayed), bool(self.replayed)
        self.means = MinibatchMeans("kl_replay")

    def loss(self, batch: Minibatch, new: PolicyOutput) -> TermLoss:
        kl = sum(
            (
                gaussian_kl(m, s, *_mean_std(self.policy.normalised_distribution(x)))
                for x, m, s in zip(
                    batch.columns["replay_inputs"],
                    batch.columns["replay_means"],
                    batch.columns["replay_stds"],
                )
            ),
            start=torch.zeros(()),
        )
        return self.lam * kl, {"kl_replay": kl.detach()}

    def stats(self, rollout: Rollout) -> Stats:
        return self.means.means() if self.replayed else {"kl_replay": None}

    def checkpoint_state(self) -> dict:
        return {"reservoir": self.reservoir.state_dict(), "draws": self.draws.get_state()}

    def load_checkpoint_state(self, state: dict) -> None:
        self.reservoir.load_state_dict(state["reservoir"])
        self.draws.set_state(state["draws"])


def _mean_std(dist: torch.distributions.Normal) -> tuple[torch.Tensor, torch.Tensor]:
    return dist.mean, dist.stddev
