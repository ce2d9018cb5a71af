import numpy as np
import torch

from dpa_learner.obs_normalizer import ObsNormalizer
from dpa_learner.reward_scaler import RewardScaler


def test_scaled_discounted_returns_have_about_unit_std():
    rng = np.random.default_rng(0)
    scaler = RewardScaler(num_envs=8, gamma=0.99)
    scaled_returns = np.zeros(8)
    seen = []
    for t in range(3000):
        rewards = 5.0 + 3.0 * rng.normal(size=8)  # a runner earning ~5 per step
        done = np.full(8, t % 500 == 499)
        scaled = scaler.scale(rewards, done)
        assert np.all(np.sign(scaled) == np.sign(rewards))  # scaled, never shifted
        scaled_returns = scaled_returns * 0.99 + scaled
        seen.append(scaled_returns.copy())
        scaled_returns[done] = 0.0
    assert 0.5 < np.std(np.concatenate(seen[1000:])) < 2.0


def test_state_round_trips():
    a, b = RewardScaler(2, 0.99), RewardScaler(2, 0.99)
    for r in ([1.0, 2.0], [3.0, -1.0]):
        a.scale(np.array(r), np.array([False, False]))
    b.load_state_dict(a.state_dict())
    x = np.array([0.5, 0.5])
    np.testing.assert_array_equal(a.scale(x, np.array([True, False])), b.scale(x, np.array([True, False])))


def test_statistics_are_an_obs_normalizers_bit_for_bit():
    # The scaler folds the returns in its own faster way: it must be ObsNormalizer.update's.
    rng = np.random.default_rng(3)
    scaler, reference = RewardScaler(num_envs=64, gamma=0.99), ObsNormalizer(1)
    returns = np.zeros(64)
    for t in range(3000):
        rewards = rng.normal(2.0, 4.0, size=64) * rng.choice([1e-3, 1.0, 1e3])
        done = rng.random(64) < 0.01
        scaled = scaler.scale(rewards, done)
        returns = returns * 0.99 + rewards
        reference.update(torch.as_tensor(returns).reshape(-1, 1))
        expected = np.clip(rewards / np.sqrt(reference.var.item() + 1e-8), -10.0, 10.0)
        np.testing.assert_array_equal(scaled, expected)
        for name in ("mean", "var", "count"):
            assert torch.equal(getattr(scaler.stats, name), getattr(reference, name)), (t, name)
        returns[done] = 0.0
