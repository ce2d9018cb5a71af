"""The scoreboard's streams: seeded batch streams with switches (and flips) at known times."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterator
from pathlib import Path

import numpy as np

from dpa_bringup.scoreboard.ground_truth import TRUTH_MIN_STEPS, TrueFlip
from dpa_msgs_py.records import StepBatch
from dpa_sim.morphology import shipped
from dpa_sim.robot_batch import RobotBatch

TASKS = ("vanilla", "bigleg")
FLIP_EVERY = 150  # flip stream: mean steps between scripted flips of one env
FLIP_HOLD = (2, 200)  # flip stream: steps a scripted flip lasts (uniform, inclusive)
FLIP_REST = 40  # flip stream: steps an env stays upright after a scripted flip before the next
GENTLE_ACTIONS = 0.5  # flip stream: random actions scaled so that no cheetah flips by itself

Actor = Callable[[StepBatch], np.ndarray]  # a batch in, one action row per env out


def random_actor(seed: int) -> Actor:
    rng = np.random.default_rng(seed)
    return lambda batch: rng.uniform(-1.0, 1.0, size=(batch.num_envs, batch.shape.act_dim))


def policy_actor(anchors: Path, seed: int) -> tuple[Actor, str]:
    """Act like the learner with the best anchor of a store: sample, then clip to [-1, 1]."""
    import torch

    from dpa_learner.anchor_store import AnchorStore

    store = AnchorStore(anchors)
    best = max(store.list(), key=lambda e: e.score, default=None)
    if best is None:
        raise ValueError(f"anchor store {anchors} holds no anchors")
    policy = store.get(best.id).policy
    generator = torch.Generator().manual_seed(seed)

    def act(batch):  # (a policy that sees the task is told the one it was good at, on every body)
        obs = policy.with_task(batch.obs, best.task)
        return np.clip(policy.sample(obs, generator).actions.numpy(), -1.0, 1.0).astype(np.float64)

    return act, best.id


def fresh_learner(seed: int, num_envs: int, total_env_steps: int, store_dir: Path):
    """A ContinualLearner (LearnerConfig's defaults, oracle task labels): as an actor
    (`.on_batch`) it learns from every batch it answers, as in `dpa train`; its anchors go to
    `store_dir`."""
    from dpa_learner.config import LearnerConfig
    from dpa_learner.continual_learner import ContinualLearner

    config = LearnerConfig()
    config.total_env_steps = total_env_steps
    config.ppo.seed = seed
    shape = RobotBatch(shipped(TASKS[0]), num_envs=num_envs).reset()[0].shape
    return ContinualLearner(config, shape, store_dir)


def switch_stream(
    actor: Actor, seed: int, num_envs: int, switch_every: int, switches: int
) -> Iterator[StepBatch]:
    """vanilla, bigleg, vanilla, ...: a switch every `switch_every` env-steps, `switches` times."""
    sim = RobotBatch(shipped(TASKS[0]), num_envs=num_envs, seed=seed)
    batch, _ = sim.reset()
    yield batch
    per_task = switch_every // num_envs
    for task_index in range(switches + 1):
        for k in range(per_task):
            last = k == per_task - 1 and task_index < switches
            switch_to = shipped(TASKS[(task_index + 1) % len(TASKS)]) if last else None
            batch, _ = sim.step(actor(batch), switch_to=switch_to)
            yield batch


def _upside_down(sim: RobotBatch, i: int) -> None:
    qpos = sim.data(i).qpos.copy()
    qpos[1], qpos[2] = -0.6, math.pi  # low, half a turn about the pitch axis: on its back
    sim.set_state(i, qpos, np.zeros(sim.model.nv))


def _upright(sim: RobotBatch, i: int) -> None:
    qpos = sim.model.qpos0.copy()
    qpos[0] = sim.data(i).qpos[0]  # where it lay, standing in the initial pose
    sim.set_state(i, qpos, np.zeros(sim.model.nv))


class FlipStream:
    """Gentle random actions on vanilla (no cheetah flips by itself) with flips by script.

    At seeded random times an env is turned onto its back and, a random number of steps
    later, set upright again; it then stays upright at least `FLIP_REST` steps, so that one
    scripted flip is not mistaken for the next. `flips` are the scripted flips that lasted at least
    `TRUTH_MIN_STEPS` steps (the ground truth), `blips` the shorter ones (too brief to call
    either way: an event on one is not judged).
    """

    def __init__(self, seed: int, num_envs: int, steps: int) -> None:
        self.seed, self.num_envs, self.steps = seed, num_envs, steps
        self.flips: list[TrueFlip] = []
        self.blips: list[TrueFlip] = []

    def batches(self) -> Iterator[StepBatch]:
        rng = np.random.default_rng(self.seed)
        act = random_actor(self.seed + 1)
        sim = RobotBatch(shipped(TASKS[0]), num_envs=self.num_envs, seed=self.seed)
        batch, _ = sim.reset()
        yield batch
        start = np.full(self.num_envs, -1)  # step id of a scripted flip's first batch (-1: none)
        right_at = np.zeros(self.num_envs, dtype=np.int64)
        rest_until = np.zeros(self.num_envs, dtype=np.int64)
        for t in range(self.steps):
            next_id = batch.step_id + 1
            for i in range(self.num_envs):
                if start[i] < 0 and t >= rest_until[i] and rng.random() < 1.0 / FLIP_EVERY:
                    _upside_down(sim, i)
                    start[i], right_at[i] = next_id, t + rng.integers(FLIP_HOLD[0], FLIP_HOLD[1] + 1)
                elif start[i] >= 0 and right_at[i] == t:
                    _upright(sim, i)
                    self._record(TrueFlip(i, int(start[i]), next_id - 1, recovered=True))
                    start[i], rest_until[i] = -1, t + FLIP_REST
            batch, _ = sim.step(GENTLE_ACTIONS * act(batch))
            for i in np.flatnonzero(batch.done & (start >= 0)):  # the episode ended first
                self._record(TrueFlip(int(i), int(start[i]), batch.step_id, recovered=False))
                start[i] = -1
            yield batch
        for i in np.flatnonzero(start >= 0):
            self._record(TrueFlip(int(i), int(start[i]), batch.step_id, recovered=False))

    def _record(self, flip: TrueFlip) -> None:
        (self.flips if flip.end - flip.start + 1 >= TRUTH_MIN_STEPS else self.blips).append(flip)
