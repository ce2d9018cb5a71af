"""Every detector runs unchanged on another robot's stream: their sizes come from the batch."""

import numpy as np
import pytest

from dpa_detector.config import METHODS, DetectorConfig
from dpa_detector.detection_session import DetectionSession
from dpa_sim.morphology import shipped
from dpa_sim.robot_batch import RobotBatch


@pytest.mark.parametrize(("robot", "other"), [("hopper", "bigthigh"), ("ant", "biglegs")])
def test_every_method_reads_a_stream_of_another_robot_across_a_body_switch(robot, other):
    session = DetectionSession(DetectorConfig(methods=list(METHODS)))
    sim = RobotBatch(shipped("vanilla", robot), num_envs=8, seed=3)
    batch, _ = sim.reset()
    session.observe(batch)
    rng = np.random.default_rng(3)
    falls = 0
    for t in range(400):
        switch = shipped(other, robot) if t == 200 else None
        batch, ended = sim.step(rng.uniform(-1, 1, size=(8, sim.act_dim)), switch_to=switch)
        session.observe(batch)
        falls += sum(e.terminated for e in ended)
    counters = session.counters
    assert counters.batches == 401 and counters.missed == 0 and counters.malformed == 0
    assert batch.task == other and batch.obs.shape == (8, sim.obs_dim)
    if robot == "hopper":  # every unhealthy end is a fall, reported at once, and nothing else is
        assert counters.flips == falls > 0 and counters.recoveries == 0
