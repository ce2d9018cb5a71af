import time

import numpy as np
import pytest

from dpa_detector.config import StateGmmConfig
from dpa_detector.state_gmm_detector import StateGmmDetector, TaskModel
from dpa_sim.morphology import GeomScale, Morphology, shipped
from dpa_sim.robot_batch import RobotBatch

N = 16
# Longer legs that really lift the body: its states differ clearly from vanilla's. (bigleg's
# barely do under random actions; that weakness is the scoreboard's business, not a unit test's.)
TALL = Morphology(
    "tall", {s: GeomScale(length=1.5) for s in ("bthigh", "bshin", "fthigh", "fshin")}, move_children=True
)
# Short episodes put several episode starts into each small warm-up.
SIM = dict(num_envs=N, seed=0, max_episode_steps=100)


def small_config(**kwargs) -> StateGmmConfig:
    """A warm-up 8x shorter than the default; its noisier calibration gets a wider margin."""
    return StateGmmConfig(
        **{"warmup_steps": 4096, "window_steps": 1024, "probe_steps": 1024, "rate_margin": 2.0, **kwargs}
    )


def run(det, bodies, steps_each=500, seed=0, between=None):
    """Gentle random actions on each body in turn (the sim's own switch between them)."""
    sim = RobotBatch(bodies[0], **{**SIM, "seed": seed})
    rng = np.random.default_rng(seed)
    batch, _ = sim.reset()
    det.observe(batch)
    events = []
    for k in range(len(bodies)):
        for t in range(steps_each):
            if between is not None:
                between(sim, k * steps_each + t)
            last = t == steps_each - 1 and k + 1 < len(bodies)
            batch, _ = sim.step(0.5 * rng.uniform(-1, 1, (N, 6)), switch_to=bodies[k + 1] if last else None)
            events += det.observe(batch)
    return events


def test_a_change_of_body_fires_soon_and_a_return_to_a_known_one_is_recognised():
    det = StateGmmDetector(small_config())
    events = run(det, [shipped("vanilla"), TALL, shipped("vanilla")])
    assert [(e.from_task, e.to_task) for e in events] == [("task_0", "task_1"), ("task_1", "task_0")]
    switches = [500 * N, 1000 * N]
    for event, switch in zip(events, switches):
        # the window must fill with new states, then the probe gathers probe_steps more
        assert switch < event.env_steps <= switch + 1024 + 1024 + 2048
        assert event.score > event.threshold
    assert set(det.models) == {"task_0", "task_1"} and det.task == "task_0"


def test_no_alarm_while_the_body_stays_the_same():
    det = StateGmmDetector(small_config())
    assert run(det, [shipped("vanilla")], steps_each=1000, seed=1) == []
    assert det.phase == "watch" and det.rate < det.models["task_0"].rate_threshold


def test_an_alarm_the_current_gmm_still_explains_is_dropped():
    def knock_over(sim, t):  # at step 400 every cheetah is put on its back for 3 steps
        if t in (400, 403):
            for i in range(N):
                qpos = sim.model.qpos0.copy() if t == 403 else sim.data(i).qpos.copy()
                qpos[0] = sim.data(i).qpos[0]
                if t == 400:
                    qpos[1], qpos[2] = -0.6, np.pi
                sim.set_state(i, qpos, np.zeros(sim.model.nv))

    det = StateGmmDetector(small_config())
    seen = []
    original = det._start

    def spy(phase, keep_gathered=False):
        seen.append(phase)
        original(phase, keep_gathered)

    det._start = spy
    assert run(det, [shipped("vanilla")], steps_each=700, between=knock_over) == []
    assert seen == ["watch", "probe", "watch"]  # fitted, alarmed, then let it go


def test_thresholds_are_calibrated_on_held_out_states():
    sim = RobotBatch(shipped("vanilla"), **SIM)
    rng = np.random.default_rng(2)
    sim.reset()
    states = np.concatenate([sim.step(0.5 * rng.uniform(-1, 1, (N, 6)))[0].final_obs for _ in range(256)])
    cfg = small_config(state_quantile=0.95, rate_margin=1.5)
    model = TaskModel("task_0", states, cfg)
    held_out = states[int(round(len(states) * 0.75)) :]
    nll = model.nll(held_out)
    assert model.state_threshold == pytest.approx(np.quantile(nll, 0.95))
    ood = nll > model.state_threshold
    worst = max(ood[i : i + 1024].mean() for i in range(len(ood) - 1024 + 1))
    assert model.rate_threshold == pytest.approx(1.5 * max(worst, 0.05))
    # another body's states are out of distribution far more often than the threshold allows
    tall = RobotBatch(TALL, **SIM)
    tall.reset()
    other = np.concatenate([tall.step(0.5 * rng.uniform(-1, 1, (N, 6)))[0].final_obs for _ in range(64)])
    assert model.ood_rate(other) > 3 * model.rate_threshold


def test_scoring_a_batch_is_cheap():
    det = StateGmmDetector(small_config())
    run(det, [shipped("vanilla")], steps_each=300)
    model = det.models["task_0"]
    states = np.random.default_rng(0).standard_normal((N, 17))
    times = []
    for _ in range(200):
        t0 = time.perf_counter()
        model.nll(states)
        times.append(time.perf_counter() - t0)
    assert np.median(times) < 2e-3


@pytest.mark.parametrize(
    "bad",
    [
        dict(warmup_steps=1),
        dict(holdout_fraction=0.0),
        dict(holdout_fraction=1.0),
        dict(state_quantile=1.0),
        dict(n_components=0),
        dict(covariance_type="spherical"),
        dict(rate_margin=0.0),
        dict(window_steps=0),
    ],
)
def test_bad_config_is_refused(bad):
    with pytest.raises(ValueError):
        StateGmmDetector(StateGmmConfig(**bad))
