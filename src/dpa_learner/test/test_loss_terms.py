"""The loss terms' shape: what the update asks of a term, and when; a minibatch's columns."""

import pytest
import torch
from test_ppo import ACT_DIM, OBS_DIM, rollout, small_config

from dpa_learner.config import ConsolidationConfig
from dpa_learner.loss_terms import METHODS, Consolidation, LossTerm, PPOObjective, Rollout
from dpa_learner.ppo import PPO


class Probe(LossTerm):
    """A term that adds a column, gives no loss, and writes down what it was asked."""

    def __init__(self, ppo: PPO) -> None:
        self.ppo, self.calls = ppo, []

    def prepare(self, rollout: Rollout) -> None:
        self.calls.append("prepare")
        rollout.add_columns("probe", [torch.arange(len(rollout), dtype=torch.float32)])

    def loss(self, batch, new) -> torch.Tensor:
        self.calls.append("loss")
        self.seen = getattr(self, "seen", []) + batch.columns["probe"][0].long().tolist()
        assert new.mean.requires_grad and new.mean.shape == batch.actions.shape
        return torch.zeros(()), {}

    def stats(self, rollout: Rollout) -> dict:
        self.calls.append(("stats", float(self.ppo.policy.obs_normalizer.count)))
        return {}


def test_each_term_is_prepared_once_asked_every_minibatch_and_reports_before_the_normaliser_moves():
    ppo = PPO(OBS_DIM, ACT_DIM, small_config(update_epochs=3, num_minibatches=4))
    probe = Probe(ppo)
    ppo.terms.append(probe)
    buffer = rollout(ppo)
    ppo.update(buffer, [], lam=0.0)
    assert probe.calls == ["prepare", *["loss"] * 12, ("stats", 0.0)]
    # Every sample in every epoch, each once: the column followed the shuffled rows.
    assert sorted(probe.seen) == sorted(list(range(len(buffer.transitions()))) * 3)
    assert float(ppo.policy.obs_normalizer.count) == len(buffer.transitions())


def test_a_minibatch_holds_each_columns_rows_as_contiguous_copies():
    ppo = PPO(OBS_DIM, ACT_DIM, small_config())
    data = rollout(ppo).transitions()
    normalised = ppo.policy.normalise(data.obs)
    table = Rollout(data, normalised, [], 0.0, None)
    wide, flat = torch.randn(len(data), 3), torch.randn(len(data))
    table.add_columns("extra", [wide, flat])
    idx = torch.tensor([5, 0, 17, 3])
    batch = table.minibatch(idx)
    assert torch.equal(batch.obs, normalised[idx]) and torch.equal(batch.advantages, data.advantages[idx])
    assert torch.equal(batch.old_log_probs, data.log_probs[idx])
    got_wide, got_flat = batch.columns["extra"]
    assert torch.equal(got_wide, wide[idx]) and torch.equal(got_flat, flat[idx])
    assert got_wide.is_contiguous() and got_flat.is_contiguous()
    with pytest.raises(RuntimeError, match="before the first minibatch"):
        table.add_columns("late", [flat])
    with pytest.raises(ValueError, match="taken"):
        Rollout(data, normalised, [], 0.0, None).add_columns("", [flat])


def test_consolidation_is_a_registered_method_whose_term_replaces_the_clipping():
    assert METHODS["consolidation"] is Consolidation
    plain = PPO(OBS_DIM, ACT_DIM, small_config())
    consolidating = PPO(
        OBS_DIM, ACT_DIM, small_config(), {"consolidation": ConsolidationConfig(enabled=True, depth=3)}
    )
    disabled = PPO(OBS_DIM, ACT_DIM, small_config(), {"consolidation": ConsolidationConfig(enabled=False)})
    objectives = [next(t for t in ppo.terms if isinstance(t, PPOObjective)) for ppo in (plain, consolidating)]
    assert [o.clip_surrogate for o in objectives] == [True, False]
    assert plain.cascade is None and disabled.cascade is None
    assert consolidating.cascade is consolidating.methods[0].cascade
