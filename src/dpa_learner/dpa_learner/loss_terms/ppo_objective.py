"""PPO's own loss: the clipped surrogate, the value loss and the entropy bonus (as CleanRL's
ppo_continuous_action.py), -L_CLIP + c_v * L_V - c_e * H."""

from __future__ import annotations

import torch

from dpa_learner.config import PPOConfig
from dpa_learner.loss_terms.rollout import Minibatch, PolicyOutput, Rollout
from dpa_learner.loss_terms.term import LossTerm, MinibatchMeans, Stats, TermLoss


class PPOObjective(LossTerm):
    def __init__(self, config: PPOConfig, clip_surrogate: bool = True) -> None:
        self.config = config
        # False with a term that holds the policy near its old self in its own way (Policy
        # Consolidation's beta KL): the surrogate is then the plain -mean(A * ratio).
        self.clip_surrogate = clip_surrogate

    def prepare(self, rollout: Rollout) -> None:
        self.means = MinibatchMeans("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction")

    def loss(self, batch: Minibatch, new: PolicyOutput) -> TermLoss:
        cfg = self.config
        log_ratio = new.log_prob - batch.old_log_probs
        ratio = log_ratio.exp()
        with torch.no_grad():
            # The low-variance estimator of KL(old || new) (Schulman's "k3").
            approx_kl = ((ratio - 1) - log_ratio).mean()
            clip_fraction = ((ratio - 1.0).abs() > cfg.clip_coef).float().mean()

        advantages = batch.advantages
        if cfg.norm_adv:
            advantages = (advantages - advantages.mean()) / (advantages.std() + 1e-8)

        if self.clip_surrogate:
            # Clipped surrogate: the pessimistic one of the two objectives.
            policy_loss = torch.max(
                -advantages * ratio,
                -advantages * ratio.clamp(1 - cfg.clip_coef, 1 + cfg.clip_coef),
            ).mean()
        else:
            policy_loss = (-advantages * ratio).mean()

        value, returns, old_values = new.value, batch.returns, batch.old_values
        if cfg.clip_value_loss:
            value_clipped = old_values + (value - old_values).clamp(-cfg.clip_coef, cfg.clip_coef)
            value_loss = (
                0.5 * torch.max((value - returns).square(), (value_clipped - returns).square()).mean()
            )
        else:
            value_loss = 0.5 * (value - returns).square().mean()

        entropy = new.entropy.mean()
        logged = {
            "policy_loss": policy_loss.detach(),
            "value_loss": value_loss.detach(),
            "entropy": entropy.detach(),
            "approx_kl": approx_kl,
            "clip_fraction": clip_fraction,
        }
        return policy_loss + cfg.vf_coef * value_loss - cfg.ent_coef * entropy, logged

    def stats(self, rollout: Rollout) -> Stats:
        return self.means.means()
