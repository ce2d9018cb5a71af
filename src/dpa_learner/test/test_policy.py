import numpy as np
import pytest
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


def test_a_policy_that_sees_the_task_takes_its_one_hot_after_the_state_unnormalised():
    policy = ActorCritic(17, 6, seed=0, task_names=("vanilla", "bigleg"))
    inputs = policy.with_task(OBS, "bigleg")
    assert inputs.shape == (8, 19) and policy.input_dim == 19
    np.testing.assert_array_equal(inputs[:, :17], OBS)
    np.testing.assert_array_equal(inputs[:, 17:], np.tile([0.0, 1.0], (8, 1)))
    as_vanilla = policy.set_task(torch.as_tensor(inputs), "vanilla")
    np.testing.assert_array_equal(as_vanilla.numpy(), policy.with_task(OBS, "vanilla"))
    # The normaliser learns the states only, and the one-hot reaches the networks as it is.
    policy.update_normalizer(torch.as_tensor(inputs) * 3.0 + 1.0)
    assert policy.obs_normalizer.mean.shape == (17,) and float(policy.obs_normalizer.count) == 8
    seen = policy.normalise(torch.as_tensor(inputs))
    np.testing.assert_array_equal(seen[:, 17:].numpy(), inputs[:, 17:])
    assert not torch.allclose(seen[:, :17], torch.as_tensor(OBS, dtype=torch.float32))
    # The task changes what it does at the same states.
    a = policy.distribution(torch.as_tensor(inputs, dtype=torch.float32)).mean
    b = policy.distribution(as_vanilla.float()).mean
    assert not torch.equal(a, b)
    with pytest.raises(ValueError, match="not 'backward'"):
        policy.with_task(OBS, "backward")


def test_task_names_travel_in_the_state_dict_and_a_task_blind_one_is_unchanged():
    policy = ActorCritic(17, 6, [32], seed=2, task_names=("vanilla", "backward"))
    copy = ActorCritic.from_state_dict(policy.state_dict())
    assert copy.task_names == ("vanilla", "backward") and copy.obs_dim == 17
    inputs = torch.as_tensor(policy.with_task(OBS, "backward"), dtype=torch.float32)
    torch.testing.assert_close(copy.distribution(inputs).mean, policy.distribution(inputs).mean)
    corrupt = {**policy.state_dict(), "task_names_utf8": torch.tensor([0xFF, 0xFE], dtype=torch.uint8)}
    with pytest.raises(ValueError, match="not UTF-8"):
        ActorCritic.from_state_dict(corrupt)
    with pytest.raises(ValueError, match=r"for the tasks \['vanilla', 'backward'\]"):
        ActorCritic(17, 6, [32], task_names=("backward", "vanilla")).load_state_dict(policy.state_dict())
    blind = ActorCritic(17, 6, seed=2)
    assert "task_names_utf8" not in blind.state_dict()  # weight files from before task input load as ever
    assert blind.with_task(OBS, "anything") is OBS
    with pytest.raises(ValueError, match="distinct"):
        ActorCritic(17, 6, task_names=("vanilla", "vanilla"))
