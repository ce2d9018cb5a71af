import numpy as np
import pytest

from dpa_detector.config import RewardDetectorConfig
from dpa_detector.reward_detector import RewardDeclineDetector
from dpa_sim.config import FlipOptions
from dpa_sim.morphology import shipped
from dpa_sim.robot_batch import RobotBatch

EPISODE = 50  # short episodes keep the test fast; the detector is told to judge episodes this long
N = 16


def detector(**kwargs) -> RewardDeclineDetector:
    return RewardDeclineDetector(RewardDetectorConfig(min_episode_steps=EPISODE, **kwargs))


def run(det, amplitudes, seed=0):
    """One episode per amplitude (random actions scaled by it: larger ones pay more control cost).

    Returns the detector's events with the index of the episode that ended when each fired.
    """
    sim = RobotBatch(shipped("vanilla"), num_envs=N, seed=seed, max_episode_steps=EPISODE)
    rng = np.random.default_rng(seed)
    batch, _ = sim.reset()
    det.observe(batch)
    events = []
    for episode, amplitude in enumerate(amplitudes):
        for _ in range(EPISODE):
            batch, _ = sim.step(amplitude * rng.uniform(-1, 1, size=(N, 6)))
            events += [(episode, c) for c in det.observe(batch)]
    return events


def test_a_sustained_decline_of_the_returns_fires_soon_and_once():
    # Returns drop by ~9 per episode (control cost) when the amplitude goes 0.3 -> 1.0 at episode 4.
    events = run(detector(), [0.3] * 4 + [1.0] * 6)
    assert len(events) == 1, events
    episode, change = events[0]
    assert episode == 4  # the first round of worse episodes: ~10 reference sds each
    assert (change.method, change.from_task, change.to_task) == ("reward", "task_0", "task_1")
    assert change.score > change.threshold == 24.0


def test_rising_or_steady_returns_never_fire():
    assert run(detector(), np.linspace(1.0, 0.2, 12)) == []  # a learning curve: returns improve
    assert run(detector(), [0.6] * 12, seed=1) == []  # nothing changes


def test_cut_episodes_are_not_judged_but_terminated_ones_are():
    det = detector()
    sim = RobotBatch(shipped("vanilla"), num_envs=N, seed=0, max_episode_steps=EPISODE)
    det.observe(sim.reset()[0])
    bodies = [shipped("bigleg"), shipped("vanilla")]
    for k in range(200):  # a switch every 30 steps cuts every episode short of EPISODE steps
        switch = bodies[(k // 30) % 2] if k % 30 == 29 else None
        assert det.observe(sim.step(np.ones((N, 6)), switch_to=switch)[0]) == []
    assert len(det.reference) == 0

    sim = RobotBatch(shipped("vanilla"), num_envs=2, seed=0, flip=FlipOptions(terminate_on_flip=True))
    det = detector()
    det.observe(sim.reset()[0])
    qpos = sim.data(0).qpos.copy()
    qpos[1], qpos[2] = -0.6, np.pi  # on its back: the episode terminates on its first contact
    sim.set_state(0, qpos, np.zeros(sim.model.nv))
    for _ in range(20):
        batch, _ = sim.step(np.zeros((2, 6)))
        det.observe(batch)
    assert len(det.reference) >= 1  # the short terminated episode was judged


def test_returns_are_summed_per_env_from_the_batches():
    det = detector(min_reference=3, reference_episodes=4)
    sim = RobotBatch(shipped("vanilla"), num_envs=3, seed=0, max_episode_steps=EPISODE)
    det.observe(sim.reset()[0])
    total = np.zeros(3)
    for _ in range(EPISODE):
        batch, ended = sim.step(np.full((3, 6), 0.2))
        total += batch.reward
        det.observe(batch)
    np.testing.assert_allclose(sorted(det.reference), sorted(e.episode_return for e in ended))
    np.testing.assert_allclose(sorted(det.reference), sorted(total))


@pytest.mark.parametrize(
    "bad",
    [
        dict(min_episode_steps=0),
        dict(min_reference=1),
        dict(min_reference=40, reference_episodes=32),
        dict(min_relative_spread=-0.1),
        dict(cusum_k=-1.0),
        dict(cusum_h=0.0),
    ],
)
def test_bad_config_is_refused(bad):
    with pytest.raises(ValueError):
        RewardDeclineDetector(RewardDetectorConfig(**bad))
