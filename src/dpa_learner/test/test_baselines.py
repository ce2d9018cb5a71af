"""The field's baselines as loss terms: online EWC and behaviour-cloning replay."""

from __future__ import annotations

import pytest
import torch
from test_ppo import ACT_DIM, OBS_DIM, an_anchor, parameters, rollout, small_config

from dpa_learner.config import BCReplayConfig, EWCConfig
from dpa_learner.loss_terms import EWC, BCReplay, PolicyOutput, Rollout
from dpa_learner.loss_terms.bc_replay import StateReservoir
from dpa_learner.ppo import PPO


def _ppo(backend: str = "eager", ewc: float | None = None, replay: float | None = None, **ppo) -> PPO:
    methods = {
        "ewc": EWCConfig(enabled=ewc is not None, lam=ewc or 0.0),
        "bc_replay": BCReplayConfig(enabled=replay is not None, lam=replay or 0.0, buffer_size=64),
    }
    return PPO(OBS_DIM, ACT_DIM, small_config(update_backend=backend, **ppo), methods)


def _term(ppo: PPO, kind: type):
    return next(t for t in ppo.terms if isinstance(t, kind))


def _two_tasks(ppo: PPO, anchors=(), lam=0.0, updates_each: int = 2) -> list:
    """Updates on task a (sign -1), then on task b (sign +1); the stats of each."""
    stats, tasks = [], ["a"] * updates_each + ["b"] * updates_each
    for k, task in enumerate(tasks):
        buffer = rollout(ppo, seed=k, sign=-1.0 if task == "a" else 1.0)
        stats.append(ppo.update(buffer, list(anchors), lam, ["a"] * len(anchors), task))
    return stats


# --- online EWC ---------------------------------------------------------------------------


def test_ewc_takes_the_fisher_and_the_centre_at_the_task_change_and_penalises_from_then_on():
    ppo = _ppo(ewc=100.0)
    ewc = _term(ppo, EWC)
    ppo.update(rollout(ppo, seed=0), [], 0.0, task="a")
    stats = ppo.update(rollout(ppo, seed=1), [], 0.0, task="a")
    assert not ewc.fisher and stats.ewc_penalty is None  # still on the first task
    at_change = {n: p.detach().clone() for n, p in ppo.policy.named_parameters()}
    stats = ppo.update(rollout(ppo, seed=2, sign=-1.0), [], 0.0, task="b")
    assert ewc.tasks_consolidated == 1 and stats.ewc_penalty > 0  # the weights moved off the centre
    assert sorted(ewc.fisher) == sorted(n for n in at_change if n.startswith("actor"))  # no critic
    for n, f in ewc.fisher.items():
        assert torch.equal(ewc.centre[n], at_change[n]) and (f >= 0).all() and f.sum() > 0, n
    ppo.update(rollout(ppo, seed=3, sign=-1.0), [], 0.0, task="b")
    assert ewc.tasks_consolidated == 1  # the same task again: no new consolidation


def test_the_ewc_penalty_is_zero_at_its_centre_and_its_gradient_points_back_to_it():
    ppo = _ppo(ewc=50.0)
    ewc = _term(ppo, EWC)
    for k, task in enumerate(["a", "b"]):
        ppo.update(rollout(ppo, seed=k), [], 0.0, task=task)
    policy = ppo.policy
    with torch.no_grad():  # back to the centre exactly
        for n, c in ewc.centre.items():
            policy.get_parameter(n).copy_(c)
    data = rollout(ppo, seed=9).transitions()
    table = Rollout(data, policy.normalise(data.obs), [], 0.0, None, "b")
    batch = table.minibatch(torch.arange(8))
    new = PolicyOutput(*policy.evaluate_normalised(batch.obs, batch.actions))
    loss, logged = ewc.loss(batch, new)
    assert loss.item() == 0.0 and logged["ewc_penalty"].item() == 0.0
    weight = policy.get_parameter("actor_mean.4.weight")
    with torch.no_grad():
        weight += 0.1
    policy.zero_grad()
    loss, _ = ewc.loss(batch, new)
    loss.backward()
    expected = 50.0 * ewc.fisher["actor_mean.4.weight"] * (weight - ewc.centre["actor_mean.4.weight"])
    assert loss.item() > 0 and torch.allclose(weight.grad, expected)
    assert (weight.grad * (weight - ewc.centre["actor_mean.4.weight"]) >= 0).all()  # a step back


def test_ewc_with_the_critic_weighs_its_weights_too():
    ppo = PPO(OBS_DIM, ACT_DIM, small_config(), {"ewc": EWCConfig(enabled=True, lam=1.0, value=True)})
    for k, task in enumerate(["a", "b"]):
        ppo.update(rollout(ppo, seed=k), [], 0.0, task=task)
    assert any(n.startswith("critic") for n in _term(ppo, EWC).fisher)


def test_ewc_holds_the_weights_nearer_the_centre_than_plain_ppo():
    plain, ewc = _ppo(ewc=0.0), _ppo(ewc=1e4)
    _two_tasks(plain, updates_each=3)
    _two_tasks(ewc, updates_each=3)
    held = _term(ewc, EWC)

    def distance(ppo):  # the Fisher-weighted distance of each run to the same centre
        params = dict(ppo.policy.named_parameters())
        return sum(float((held.fisher[n] * (params[n] - held.centre[n]).square()).sum()) for n in held.names)

    assert distance(ewc) < 0.5 * distance(plain)


# --- behaviour-cloning replay ---------------------------------------------------------------


def test_the_reservoir_is_bounded_and_a_uniform_sample_of_every_state_added():
    reservoir = StateReservoir(size=500, width=1, seed=0)
    for start in range(0, 20_000, 1000):  # states 0..19999, a task per half
        reservoir.add(
            torch.arange(start, start + 1000, dtype=torch.float32).unsqueeze(1), str(start // 10_000)
        )
    kept = reservoir.states.squeeze(1)
    assert len(kept) == 500 and reservoir.seen == 20_000 and len(set(kept.tolist())) == 500
    # uniform over all 20,000: mean 10,000 (sd of a mean of 500 such: ~260), both tasks kept
    assert abs(kept.mean().item() - 10_000) < 1_300
    assert 175 < len(reservoir.of("0")) < 325
    assert all((reservoir.of("1") >= 10_000).squeeze(1)) and all((reservoir.of("0") < 10_000).squeeze(1))
    again = StateReservoir(size=500, width=1, seed=0)
    again.load_state_dict(reservoir.state_dict())
    more = torch.arange(20_000, 21_000, dtype=torch.float32).unsqueeze(1)
    reservoir.add(more, "2")
    again.add(more, "2")
    assert torch.equal(reservoir.states, again.states) and reservoir.tasks == again.tasks


def test_replay_penalises_at_stored_states_of_the_anchors_task_only():
    anchor = an_anchor()
    ppo = _ppo(replay=1.0)
    replay = _term(ppo, BCReplay)
    stats = ppo.update(rollout(ppo, seed=0), [anchor], 0.0, ["a"], task="a")
    assert stats.kl_replay is None  # nothing of task a stored before this rollout
    stats = ppo.update(rollout(ppo, seed=1, sign=-1.0), [anchor], 0.0, ["a"], task="b")
    assert stats.kl_replay > 0
    # every state replayed against the anchor is one of task a's in the reservoir
    of_a = {tuple(row) for row in ppo.policy.normalise(replay.reservoir.of("a")).tolist()}
    data = rollout(ppo, seed=2).transitions()
    table = Rollout(data, ppo.policy.normalise(data.obs), [anchor], 0.0, ["a"], "b")
    replay.prepare(table)
    (replayed,) = table._fields["replay_inputs"]
    assert len(replayed) == len(data) and {tuple(row) for row in replayed.tolist()} <= of_a
    assert len(replay.reservoir.of("b")) > 0 and len(of_a) < len(replay.reservoir.tasks)


def test_replay_pulls_the_policy_to_the_anchor_at_the_replayed_states():
    anchor = an_anchor()
    plain, replaying = (
        _ppo(replay=0.0, learning_rate=1e-2, update_epochs=10),
        _ppo(replay=20.0, learning_rate=1e-2, update_epochs=10),
    )
    for ppo in (plain, replaying):
        _two_tasks(ppo, [anchor], updates_each=2)
    states = _term(replaying, BCReplay).reservoir.of("a")
    target = anchor.distribution(states)

    def kl(ppo):
        dist = ppo.policy.distribution(states)
        ratio = (target.stddev / dist.stddev).square()
        return float(
            (0.5 * (ratio + (target.mean - dist.mean).square() / dist.stddev.square() - 1 - ratio.log()))
            .sum(-1)
            .mean()
        )

    assert kl(replaying) < 0.5 * kl(plain)


# --- both: a weight of 0 is plain PPO, exactly ------------------------------------------------


@pytest.mark.parametrize("backend", ["eager", "compiled"])
@pytest.mark.parametrize("method", ["ewc", "bc_replay"])
def test_a_weight_of_zero_gives_plain_ppos_numbers_exactly(method, backend):
    plain = PPO(OBS_DIM, ACT_DIM, small_config(update_backend=backend))
    zero = _ppo(backend, **{"ewc": {"ewc": 0.0}, "bc_replay": {"replay": 0.0}}[method])
    anchor = an_anchor()
    plain_stats, zero_stats = _two_tasks(plain, [anchor], lam=0.5), _two_tasks(zero, [anchor], lam=0.5)
    a, b = parameters(plain), parameters(zero)
    assert all(torch.equal(a[k], b[k]) for k in a)
    for p, z in zip(plain_stats, zero_stats):
        assert (p.policy_loss, p.value_loss, p.kl_anchor) == (z.policy_loss, z.value_loss, z.kl_anchor)
    measured = [getattr(s, "ewc_penalty" if method == "ewc" else "kl_replay") for s in zero_stats]
    assert measured[-1] is not None and measured[-1] > 0  # measured, not applied


@pytest.mark.parametrize("method", ["ewc", "bc_replay"])
def test_compiled_runs_the_eager_baselines_to_within_rounding(method):
    anchor = an_anchor()
    weight = {"ewc": {"ewc": 100.0}, "bc_replay": {"replay": 1.0}}[method]
    eager, compiled = _ppo("eager", **weight), _ppo("compiled", **weight)
    _two_tasks(eager, [anchor])
    _two_tasks(compiled, [anchor])
    a, b = parameters(eager), parameters(compiled)
    assert all(torch.allclose(a[k], b[k], rtol=1e-4, atol=1e-6) for k in a)
