import numpy as np
import pytest
import torch

from dpa_learner.config import ConsolidationConfig, PPOConfig
from dpa_learner.ppo import PPO
from dpa_learner.rollout_buffer import RolloutBuffer
from dpa_learner.snapshot import PolicySnapshot, gaussian_kl

OBS_DIM, ACT_DIM, NUM_STEPS, NUM_ENVS = 5, 2, 32, 4


def small_config(**overrides) -> PPOConfig:
    """eager unless a test asks for a backend: the algorithm's behaviour is the same in both
    (test_update_backend.py), and each compiled graph costs seconds to build."""
    small = dict(
        num_steps=NUM_STEPS, update_epochs=2, num_minibatches=4, hidden_size=16, update_backend="eager"
    )
    return PPOConfig(**{**small, **overrides})


def rollout(ppo: PPO, seed: int = 0, sign: float = 1.0, task: str = "") -> RolloutBuffer:
    """A synthetic rollout: the reward is for copying the first obs coordinates, times `sign`,
    into the action (two signs: two tasks); a policy that sees the task is told `task`."""
    rng, generator = np.random.default_rng(seed), torch.Generator().manual_seed(seed)
    buffer = RolloutBuffer(NUM_STEPS, NUM_ENVS, ppo.policy.input_dim, ACT_DIM)
    obs = rng.normal(size=(NUM_ENVS, OBS_DIM))
    for t in range(NUM_STEPS):
        inputs = ppo.policy.with_task(obs, task)
        actions, log_probs, values = ppo.policy.act(inputs, generator)
        rewards = -np.square(actions - sign * obs[:, :ACT_DIM]).sum(axis=1)
        truncated = np.full(NUM_ENVS, t % 10 == 9)
        terminated = np.arange(NUM_ENVS) == t % NUM_ENVS
        buffer.add(inputs, actions, log_probs, values, rewards, terminated & ~truncated, truncated, values)
        obs = rng.normal(1.0, 2.0, size=(NUM_ENVS, OBS_DIM))
    inputs = torch.as_tensor(ppo.policy.with_task(obs, task), dtype=torch.float32)
    last_values = ppo.policy.value(inputs).detach().numpy()
    buffer.compute_advantages(last_values, ppo.config.gamma, ppo.config.gae_lambda)
    return buffer


def an_anchor(seed: int = 7) -> PolicySnapshot:
    other = PPO(OBS_DIM, ACT_DIM, small_config(seed=seed)).policy
    with torch.no_grad():
        other.actor_mean[-1].bias += torch.tensor([0.8, -0.6])
        other.actor_log_std -= 0.5
    return PolicySnapshot(other)


def parameters(ppo: PPO) -> dict[str, torch.Tensor]:
    return {k: v.clone() for k, v in ppo.policy.state_dict().items()}


def test_update_returns_the_promised_stats():
    ppo = PPO(OBS_DIM, ACT_DIM, small_config())
    stats = ppo.update(rollout(ppo), [an_anchor()], lam=0.5)
    for name in (
        "policy_loss",
        "value_loss",
        "entropy",
        "kl_anchor",
        "kl_anchor_before",
        "kl_anchor_after",
        "approx_kl",
        "clip_fraction",
        "learning_rate",
        "explained_variance",
    ):
        assert np.isfinite(getattr(stats, name)), name
    assert stats.kl_anchor > 0 and stats.num_anchors == 1
    assert stats.kl_hidden is None  # no cascade


def test_uneven_minibatches_use_every_sample_and_too_few_samples_are_refused():
    ppo = PPO(OBS_DIM, ACT_DIM, small_config(num_minibatches=3))  # 128 samples: 43 + 43 + 42
    stats = ppo.update(rollout(ppo), [], lam=0.0)
    assert np.isfinite(stats.policy_loss)
    greedy = PPO(OBS_DIM, ACT_DIM, small_config(num_minibatches=100))
    with pytest.raises(ValueError, match="too few"):
        greedy.update(rollout(greedy), [], lam=0.0)


def test_same_seed_gives_identical_update_stats_and_parameters():
    def run(seed):
        ppo = PPO(OBS_DIM, ACT_DIM, small_config(seed=seed))
        stats = ppo.update(rollout(ppo, seed), [an_anchor()], lam=0.5)
        return stats, parameters(ppo)

    (stats_a, params_a), (stats_b, params_b), (stats_c, _) = run(0), run(0), run(1)
    assert stats_a == stats_b
    assert all(torch.equal(params_a[k], params_b[k]) for k in params_a)
    assert stats_a.policy_loss != stats_c.policy_loss  # the seed does matter


@pytest.mark.parametrize("backend", ["eager", "compiled"])
def test_lambda_zero_is_plain_ppo_whether_or_not_anchors_are_passed(backend):
    config = small_config(update_backend=backend)
    plain, with_anchor, penalised = (PPO(OBS_DIM, ACT_DIM, config) for _ in range(3))
    buffer = rollout(plain)  # all three start from the same weights, so one rollout fits all
    stats_plain = plain.update(buffer, [], lam=0.0)
    stats_anchor = with_anchor.update(buffer, [an_anchor()], lam=0.0)
    penalised.update(buffer, [an_anchor()], lam=1.0)

    p_plain, p_anchor, p_penalised = parameters(plain), parameters(with_anchor), parameters(penalised)
    assert all(torch.equal(p_plain[k], p_anchor[k]) for k in p_plain)
    for name in ("policy_loss", "value_loss", "entropy", "approx_kl", "clip_fraction"):
        assert getattr(stats_plain, name) == getattr(stats_anchor, name), name
    assert stats_anchor.kl_anchor > 0 and stats_plain.kl_anchor == 0  # measured, not applied
    assert not torch.equal(p_plain["actor_mean.4.bias"], p_penalised["actor_mean.4.bias"])  # lam > 0 acts


def test_a_large_lambda_pulls_the_policy_to_the_anchor():
    anchor = an_anchor()
    # A larger step and more epochs than the defaults, so that 40 steps can travel far.
    config = small_config(learning_rate=1e-2, update_epochs=10)
    plain, anchored = PPO(OBS_DIM, ACT_DIM, config), PPO(OBS_DIM, ACT_DIM, config)
    buffer = rollout(plain)
    stats_plain = plain.update(buffer, [anchor], lam=0.0)
    stats_anchored = anchored.update(buffer, [anchor], lam=20.0)
    assert stats_anchored.kl_anchor_before == stats_plain.kl_anchor_before
    assert stats_anchored.kl_anchor_after < 0.5 * stats_anchored.kl_anchor_before
    assert stats_anchored.kl_anchor_after < stats_plain.kl_anchor_after


def test_anchor_penalties_are_summed():
    ppo = PPO(OBS_DIM, ACT_DIM, small_config())
    buffer = rollout(ppo)
    anchor = an_anchor()
    one = PPO(OBS_DIM, ACT_DIM, small_config()).update(buffer, [anchor], lam=0.0).kl_anchor_before
    two = PPO(OBS_DIM, ACT_DIM, small_config()).update(buffer, [anchor, anchor], lam=0.0).kl_anchor_before
    assert two == pytest.approx(2 * one, rel=1e-6) and one > 0


def kl_at(anchor: PolicySnapshot, ppo: PPO, states: torch.Tensor, task: str) -> float:
    """KL(anchor || policy) at raw states, both told `task`."""
    inputs = torch.as_tensor(ppo.policy.with_task(states.numpy(), task))
    with torch.no_grad():
        p, q = anchor.distribution(inputs), ppo.policy.distribution(inputs)
    return float(gaussian_kl(p.mean, p.stddev, q.mean, q.stddev))


def test_a_policy_that_sees_the_task_is_held_on_the_anchor_task_and_learns_the_new_one():
    """The anchor is asked about its own task (a) at the rollout's states of task b: the
    penalty holds what the policy does on a, and what it does on b is free to move."""
    config = small_config(learning_rate=1e-2, update_epochs=10)
    held, free = (PPO(OBS_DIM, ACT_DIM, config, task_names=("a", "b")) for _ in range(2))
    anchor = held.snapshot()  # both start here: the policy that was good at a
    states = torch.as_tensor(np.random.default_rng(5).normal(1.0, 2.0, size=(256, OBS_DIM)))
    for seed in range(4):  # learn b (the other sign) for a few updates
        held.update(rollout(held, seed, sign=-1.0, task="b"), [anchor], lam=20.0, anchor_tasks=["a"])
        free.update(rollout(free, seed, sign=-1.0, task="b"), [anchor], lam=0.0, anchor_tasks=["a"])
    on_a, on_b = kl_at(anchor, held, states, "a"), kl_at(anchor, held, states, "b")
    assert on_b > 0.05  # b was learnt
    assert on_a < 0.2 * on_b  # a was held
    assert on_a < 0.2 * kl_at(anchor, free, states, "a")  # by the anchor: without it, a drifts too
    with pytest.raises(ValueError, match="anchor_tasks"):
        held.update(rollout(held, 9, task="b"), [anchor], lam=1.0)


def test_normaliser_is_fixed_during_the_update_and_takes_in_the_rollout_after():
    ppo = PPO(OBS_DIM, ACT_DIM, small_config())
    buffer = rollout(ppo)
    data = buffer.transitions()
    # Before the first step, the update recomputes exactly the stored log-probs (ratio 1).
    log_prob, _, value, _, _ = ppo.policy.evaluate(data.obs, data.actions)
    torch.testing.assert_close(log_prob, data.log_probs)
    torch.testing.assert_close(value, data.values)
    ppo.update(buffer, [], lam=0.0)
    assert ppo.policy.obs_normalizer.count.item() == NUM_STEPS * NUM_ENVS
    torch.testing.assert_close(ppo.policy.obs_normalizer.mean, data.obs.double().mean(0))


def test_learning_rate_anneals_only_when_asked():
    annealed = PPO(OBS_DIM, ACT_DIM, small_config(anneal_lr=True))
    fixed = PPO(OBS_DIM, ACT_DIM, small_config())
    for ppo in (annealed, fixed):
        ppo.set_progress(0.25)
    assert annealed.optimizer.param_groups[0]["lr"] == pytest.approx(0.75 * 3e-4)
    assert fixed.optimizer.param_groups[0]["lr"] == 3e-4
    with pytest.raises(ValueError):
        fixed.update(rollout(fixed), [], lam=-1.0)


def consolidating(depth: int = 4, **change) -> PPO:
    config = small_config(learning_rate=3e-3, update_epochs=4)
    return PPO(
        OBS_DIM, ACT_DIM, config, {"consolidation": ConsolidationConfig(enabled=True, depth=depth, **change)}
    )


def test_each_policy_of_a_cascade_moves_less_than_the_one_before_it():
    ppo = consolidating()
    start = torch.cat([p.detach().flatten() for p in ppo.policy.actor_mean.parameters()])
    for i in range(8):
        stats = ppo.update(rollout(ppo, seed=i), [], lam=0.0)
    assert np.isfinite(stats.policy_loss)
    acting = torch.cat([p.detach().flatten() for p in ppo.policy.actor_mean.parameters()])
    hidden = [torch.cat([p.detach().flatten() for p in m.parameters()]) for m in ppo.cascade.means]
    moved = [float((w - start).norm()) for w in (acting, *hidden)]
    assert stats.kl_hidden > 0  # the acting policy has moved away from its memory
    assert moved[-1] > 0, moved  # even the deepest one learns
    assert all(a > b for a, b in zip(moved, moved[1:])), moved


def kl_on_task(ppo: PPO, before: PolicySnapshot, seed: int) -> float:
    obs = rollout(ppo, seed=seed).transitions().obs
    with torch.no_grad():
        old, new = before.distribution(obs), ppo.policy.distribution(obs)
        return float(gaussian_kl(old.mean, old.stddev, new.mean, new.stddev))


def test_consolidation_holds_the_acting_policy_nearer_what_it_learned_before():
    """A task (sign +1), then another (sign -1): with the cascade's pull (omega_12 = 1) the
    acting policy ends nearer its policy at the end of the first task than without (omega_12 = 0:
    PPO with a fixed KL penalty, the cascade trained beside it but never pulling)."""
    drift = {}
    for omega_12 in (1.0, 0.0):
        ppo = consolidating(omega_12=omega_12)
        for i in range(10):
            ppo.update(rollout(ppo, seed=i), [], lam=0.0)
        first_task = ppo.snapshot()
        for i in range(10, 16):
            ppo.update(rollout(ppo, seed=i, sign=-1.0), [], lam=0.0)
        drift[omega_12] = kl_on_task(ppo, first_task, seed=99)
    assert drift[1.0] < 0.5 * drift[0.0], drift  # ~0.2x for PPO seeds 0-3
