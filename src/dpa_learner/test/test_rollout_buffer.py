import numpy as np
import pytest

from dpa_learner.rollout_buffer import RolloutBuffer

GAMMA, LAMBDA = 0.9, 0.5


def hand_example() -> RolloutBuffer:
    """3 steps x 2 envs. Env 0 is cut (truncated) at t=1; env 1 terminates at t=0."""
    buffer = RolloutBuffer(num_steps=3, num_envs=2, obs_dim=1, act_dim=1)
    rewards = [[1.0, 1.0], [2.0, 1.0], [3.0, 1.0]]
    values = [[0.5, 0.2], [0.6, 0.3], [0.7, 0.4]]
    terminated = [[False, True], [False, False], [False, False]]
    truncated = [[False, False], [True, False], [False, False]]
    # V(final_obs): read only where truncated; the 99 of the terminated env must be ignored.
    final_values = [[0.0, 99.0], [10.0, 0.0], [0.0, 0.0]]
    for t in range(3):
        buffer.add(
            np.zeros((2, 1)),
            np.zeros((2, 1)),
            np.zeros(2),
            np.array(values[t]),
            np.array(rewards[t]),
            np.array(terminated[t]),
            np.array(truncated[t]),
            np.array(final_values[t]),
        )
    buffer.compute_advantages(last_values=np.array([0.8, 5.0]), gamma=GAMMA, gae_lambda=LAMBDA)
    return buffer


def test_gae_against_a_hand_computed_example():
    buffer = hand_example()
    # Env 0:
    #   t=2  delta = 3 + 0.9 * 0.8 - 0.7 = 3.02                       A = 3.02
    #   t=1  truncated: bootstrap with V(final_obs) = 10, trace stops
    #        delta = 2 + 0.9 * 10 - 0.6 = 10.4                        A = 10.4
    #   t=0  delta = 1 + 0.9 * 0.6 - 0.5 = 1.04                       A = 1.04 + 0.45 * 10.4 = 5.72
    # Env 1:
    #   t=2  delta = 1 + 0.9 * 5 - 0.4 = 5.1                          A = 5.1
    #   t=1  delta = 1 + 0.9 * 0.4 - 0.3 = 1.06                       A = 1.06 + 0.45 * 5.1 = 3.355
    #   t=0  terminated: no bootstrap, delta = 1 - 0.2 = 0.8          A = 0.8
    expected = np.array([[5.72, 0.8], [10.4, 3.355], [3.02, 5.1]])
    np.testing.assert_allclose(buffer.advantages.numpy(), expected, rtol=1e-6)
    np.testing.assert_allclose(buffer.returns.numpy(), expected + buffer.values.numpy(), rtol=1e-6)


def test_transitions_flatten_time_major():
    data = hand_example().transitions()
    assert len(data) == 6 and data.obs.shape == (6, 1) and data.actions.shape == (6, 1)
    np.testing.assert_allclose(data.advantages.numpy()[:2], [5.72, 0.8], rtol=1e-6)


def test_buffer_refuses_overfilling_and_early_gae():
    buffer = RolloutBuffer(num_steps=1, num_envs=1, obs_dim=1, act_dim=1)
    with pytest.raises(ValueError, match="0 of 1 steps"):
        buffer.compute_advantages(np.zeros(1), GAMMA, LAMBDA)
    row = (
        np.zeros((1, 1)),
        np.zeros((1, 1)),
        *[np.zeros(1)] * 3,
        np.zeros(1, bool),
        np.zeros(1, bool),
        np.zeros(1),
    )
    buffer.add(*row)
    with pytest.raises(IndexError, match="full"):
        buffer.add(*row)
    buffer.clear()
    buffer.add(*row)
    assert buffer.full
