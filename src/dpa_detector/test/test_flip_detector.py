import math

import numpy as np
import pytest

from dpa_detector.config import FlipDetectorConfig
from dpa_detector.flip_detector import FlipDetector
from dpa_msgs_py.records import FLIP, RECOVERY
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
