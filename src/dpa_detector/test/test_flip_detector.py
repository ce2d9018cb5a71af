import math

import numpy as np
import pytest

from dpa_detector.config import FlipDetectorConfig
from dpa_detector.flip_detector import FlipDetector
from dpa_msgs_py.records import FLIP, RECOVERY
from dpa_sim.config import FlipOptions
from dpa_sim.morphology import shipped
from dpa_sim.robot_batch import RobotBatch


def upside_down(sim: RobotBatch, i: int) -> None:
    qpos = sim.data(i).qpos.copy()
    qpos[1], qpos[2] = -0.6, np.pi  # low, half a turn: on its back
    sim.set_state(i, qpos, np.zeros(sim.model.nv))


def upright(sim: RobotBatch, i: int) -> None:
    qpos = sim.model.qpos0.copy()
    qpos[0] = sim.data(i).qpos[0]
    sim.set_state(i, qpos, np.zeros(sim.model.nv))


def gait(t: int, n: int) -> np.ndarray:
    """A running cheetah: an open-loop sine gait (it moves forward and stays on its feet)."""
    phase = 0.6 * t + np.array([0.0, 0.5, 1.0, np.pi, np.pi + 0.5, np.pi + 1.0])
    return np.tile(0.5 * np.sin(phase), (n, 1))


def start(num_envs=2, **sim_kwargs):
    sim = RobotBatch(shipped("vanilla"), num_envs=num_envs, seed=0, **sim_kwargs)
    batch, _ = sim.reset()
    return sim, batch


def test_an_upside_down_cheetah_is_reported_after_k_steps_and_a_running_one_never():
    k = 7
    detector = FlipDetector(FlipDetectorConfig(confirm_steps=k))
    sim, batch = start()
    assert detector.observe(batch) == []
    upside_down(sim, 1)
    x0 = sim.data(0).qpos[0]
    events = []
    for t in range(300):
        batch, _ = sim.step(gait(t, 2))
        events += [(batch.step_id, e) for e in detector.observe(batch)]
    assert sim.data(0).qpos[0] - x0 > 2.0  # env 0 ran forward meanwhile
    assert len(events) == 1, events
    step_id, event = events[0]
    assert (event.kind, event.env, event.steps, step_id) == (FLIP, 1, k, k)  # steps 1..k held the criterion
    assert abs(event.pitch) > math.pi / 2 and event.task == "vanilla"
    assert detector.flipped.tolist() == [False, True]


def test_recovery_is_reported_with_how_long_it_was_flipped():
    detector = FlipDetector(FlipDetectorConfig(confirm_steps=5, recover_steps=4))
    sim, batch = start()
    detector.observe(batch)
    upside_down(sim, 0)
    events = []
    for t in range(60):
        if t == 30:
            upright(sim, 0)  # the 30 steps 1..30 were spent on its back
        batch, _ = sim.step(np.zeros((2, 6)))
        events += detector.observe(batch)
    assert [(e.kind, e.env) for e in events] == [(FLIP, 0), (RECOVERY, 0)]
    recovery = events[1]
    assert recovery.steps == 30 and recovery.step_id == 30 + 4
    assert not detector.flipped.any()


def test_the_pitch_angle_is_configurable():
    def flips(angle):
        detector = FlipDetector(FlipDetectorConfig(flip_angle=angle, use_contact=False, confirm_steps=3))
        sim, batch = start()
        detector.observe(batch)
        upside_down(sim, 0)
        events = []
        for _ in range(40):
            batch, _ = sim.step(np.zeros((2, 6)))
            events += detector.observe(batch)
        return [e.env for e in events if e.kind == FLIP], batch.pitch[0]

    found, pitch = flips(2.5)
    assert found == [0] and 2.5 < abs(pitch) < 3.1
    assert flips(3.1)[0] == []  # on its back it lies at ~2.98 rad: past 2.5, short of 3.1


def test_an_episode_end_ends_a_flip_quietly_and_the_new_episode_starts_clean():
    detector = FlipDetector(FlipDetectorConfig(confirm_steps=3, recover_steps=3))
    sim, batch = start(max_episode_steps=20)
    detector.observe(batch)
    upside_down(sim, 0)
    events = []
    for t in range(60):
        batch, _ = sim.step(np.zeros((2, 6)))
        events += detector.observe(batch)
        if t == 19:
            assert batch.done.all() and not detector.flipped.any()  # cleared with the episode's end
    assert [(e.kind, e.env) for e in events] == [(FLIP, 0)]  # no recovery for the reset


def test_a_gap_in_step_ids_restarts_the_count():
    detector = FlipDetector(FlipDetectorConfig(confirm_steps=4, use_contact=False))
    sim, batch = start()
    detector.observe(batch)
    upside_down(sim, 0)
    batches = [sim.step(np.zeros((2, 6)))[0] for _ in range(8)]
    events = []
    for b in batches[:3] + batches[4:7]:  # one batch lost: 3 steps, then 3 more, never 4 in a row
        events += detector.observe(b)
    assert events == []
    assert [e.kind for e in detector.observe(batches[7])] == [FLIP]


@pytest.mark.parametrize(
    "bad",
    [
        dict(flip_angle=0.0),
        dict(flip_angle=-1.0),
        dict(flip_angle=4.0),
        dict(confirm_steps=0),
        dict(recover_steps=0),
    ],
)
def test_bad_config_is_refused(bad):
    with pytest.raises(ValueError):
        FlipDetector(FlipDetectorConfig(**bad))


def test_a_fall_that_ends_the_episode_is_reported_at_once_for_every_robot_that_falls_so():
    """Hopper's fall is its unhealthy state, which ends the episode: no step follows to count,
    so the terminated step confirms it; the cheetah with terminate_on_flip the same."""
    detector = FlipDetector(FlipDetectorConfig(confirm_steps=10))
    sim = RobotBatch(shipped("vanilla", "hopper"), num_envs=3, seed=0)
    batch, _ = sim.reset()
    events, falls = [], 0
    rng = np.random.default_rng(0)
    for _ in range(200):
        batch, ended = sim.step(rng.uniform(-1, 1, size=(3, sim.act_dim)))
        events += detector.observe(batch)
        falls += sum(e.terminated for e in ended)
        assert np.array_equal(batch.flipped, batch.terminated)  # its fall is its unhealthy end
    assert falls > 3 and [e.kind for e in events] == [FLIP] * falls  # no recovery: a reset is none
    assert all(e.steps == 1 for e in events)

    cheetah = FlipDetector(FlipDetectorConfig(confirm_steps=10))
    sim, batch = start(flip=FlipOptions(terminate_on_flip=True))
    cheetah.observe(batch)
    upside_down(sim, 1)
    reported = []
    for _ in range(5):  # it lands on its back within a few steps: the episode ends there
        batch, ended = sim.step(np.zeros((2, 6)))
        reported += [(e.kind, e.env) for e in cheetah.observe(batch)]
        if ended:
            break
    assert [e.env for e in ended] == [1] and ended[0].terminated and ended[0].length < 5
    assert reported == [(FLIP, 1)]


def test_an_ant_on_its_back_is_fallen_and_one_on_its_feet_is_not():
    sim = RobotBatch(shipped("vanilla", "ant"), num_envs=2, seed=0)
    sim.reset()
    qpos = sim.model.qpos0.copy()
    qpos[2] = 0.5
    qpos[3:7] = [0.0, 1.0, 0.0, 0.0]  # half a turn about x: its z axis points down
    sim.set_state(1, qpos, np.zeros(sim.model.nv))
    batch, _ = sim.step(np.zeros((2, 8)))
    assert batch.flipped.tolist() == [False, True]
    assert batch.pitch[0] < 0.3 and batch.pitch[1] > math.pi - 0.3  # the tilt from upright
    events = []
    detector = FlipDetector(FlipDetectorConfig(confirm_steps=3))
    for _ in range(5):
        events += detector.observe(batch)
        batch, _ = sim.step(np.zeros((2, 8)))
    assert [(e.kind, e.env) for e in events] == [(FLIP, 1)]
