import numpy as np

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
