import numpy as np
import torch

from dpa_learner.policy import ActorCritic

OBS = np.random.default_rng(0).normal(size=(8, 17))


def test_act_is_deterministic_given_the_generator_and_seed():
    a = ActorCritic(17, 6, seed=3).act(OBS, torch.Generator().manual_seed(9))
    b = ActorCritic(17, 6, seed=3).act(OBS, torch.Generator().manual_seed(9))
    c = ActorCritic(17, 6, seed=3).act(OBS, torch.Generator().manual_seed(10))
    d = ActorCritic(17, 6, seed=4).act(OBS, torch.Generator().manual_seed(9))
    for x, y in zip(a, b):
        np.testing.assert_array_equal(x, y)
    assert not np.array_equal(a[0], c[0])  # other sampling noise
    assert not np.array_equal(a[2], d[2])  # other initial weights
    actions, log_probs, values = a
    assert actions.shape == (8, 6) and log_probs.shape == (8,) and values.shape == (8,)


def test_initial_actor_is_near_zero_mean_with_the_initial_std():
    policy = ActorCritic(17, 6, init_log_std=-0.5, seed=0)
    dist = policy.distribution(torch.as_tensor(OBS, dtype=torch.float32))
    assert dist.mean.abs().max() < 0.05  # output gain 0.01
    torch.testing.assert_close(dist.stddev, torch.full((8, 6), float(np.exp(-0.5))))
    # Orthogonal hidden layers with gain sqrt(2): W W^T = 2 I for a wide-to-narrow layer.
    w = policy.actor_mean[2].weight
    torch.testing.assert_close(w @ w.T, 2 * torch.eye(64), atol=1e-4, rtol=0)


def test_evaluate_agrees_with_act():
    policy = ActorCritic(17, 6, seed=1)
    actions, log_probs, values = policy.act(OBS, torch.Generator().manual_seed(0))
    log_prob, entropy, value, mean, std = policy.evaluate(
        torch.as_tensor(OBS, dtype=torch.float32), torch.as_tensor(actions)
    )
    np.testing.assert_allclose(log_prob.detach().numpy(), log_probs, rtol=1e-6)
    np.testing.assert_allclose(value.detach().numpy(), values, rtol=1e-6)
    # Entropy of a diagonal Normal: sum of 0.5 * log(2 pi e s^2).
    expected = (0.5 * torch.log(2 * torch.pi * torch.e * std.square())).sum(-1)
    torch.testing.assert_close(entropy, expected)
    assert mean.shape == (8, 6) and log_prob.requires_grad


def test_from_state_dict_rebuilds_the_same_policy():
    source = ActorCritic(17, 6, hidden_sizes=(32, 16, 8), seed=5)
    source.obs_normalizer.update(torch.as_tensor(OBS))
    copy = ActorCritic.from_state_dict(source.state_dict())
    assert [m.out_features for m in copy.actor_mean if isinstance(m, torch.nn.Linear)] == [32, 16, 8, 6]
    obs = torch.as_tensor(OBS, dtype=torch.float32)
    assert torch.equal(copy.distribution(obs).mean, source.distribution(obs).mean)
    assert torch.equal(copy.value(obs), source.value(obs))
