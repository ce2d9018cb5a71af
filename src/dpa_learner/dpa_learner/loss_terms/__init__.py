"""The parts of the PPO update's loss: each term prepares what it needs from the rollout once
per update, gives its share of each minibatch's loss, and reports the stats it owns.

* rollout        what the terms see: the update's rollout, a minibatch of it, the policy at it
* term           `LossTerm`, the shape every term has
* ppo_objective  PPO's clipped surrogate, value loss and entropy bonus
* anchor_kl      DPA's anchor penalty, lambda * KL(pi_anchor || pi_theta)
* consolidation  Policy Consolidation's cascade of hidden policies (a baseline)
* ewc            online EWC's Fisher-weighted pull to the weights at the last task change (a baseline)
* bc_replay      the KL to the anchors at replayed states of their own tasks (a baseline)

A new anchoring method is a module here with its `LossTerm` and an entry in METHODS; its
parameters are the LearnerConfig section of the same name (with an `enabled` switch), which
`method_sections` hands to `PPO`.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from dpa_learner.config import PPOConfig
from dpa_learner.loss_terms.anchor_kl import AnchorKL
from dpa_learner.loss_terms.bc_replay import BCReplay
from dpa_learner.loss_terms.consolidation import Consolidation, PolicyCascade
from dpa_learner.loss_terms.ewc import EWC
from dpa_learner.loss_terms.ppo_objective import PPOObjective
from dpa_learner.loss_terms.rollout import Minibatch, PolicyOutput, Rollout
from dpa_learner.loss_terms.term import LossTerm, Stats, TermLoss
from dpa_learner.policy import ActorCritic

# The anchoring methods a run may enable beside DPA's anchor (which every update has), by
# the name of their LearnerConfig section: METHODS[name](policy, ppo_config, section) where
# the section is `enabled`.
METHODS: dict[str, Callable[[ActorCritic, PPOConfig, Any], LossTerm]] = {
    "consolidation": Consolidation,
    "ewc": EWC,
    "bc_replay": BCReplay,
}


def method_sections(learner_config: Any) -> dict[str, Any]:
    """Each anchoring method's config section (LearnerConfig.<name>), by name."""
    return {name: getattr(learner_config, name) for name in METHODS}


__all__ = [
    "METHODS",
    "AnchorKL",
    "BCReplay",
    "Consolidation",
    "EWC",
    "LossTerm",
    "Minibatch",
    "PPOObjective",
    "PolicyCascade",
    "PolicyOutput",
    "Rollout",
    "Stats",
    "TermLoss",
    "method_sections",
]
