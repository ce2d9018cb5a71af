"""One evaluated episode as frames: what the evaluator scores, seen by the sim's camera.

The episode is the evaluator's (`evaluation.policy_actions` on the sim's core, its reward
shaping and episode length), so its return is the one `dpa watch` prints and the evaluator
would score. Each frame says the task, the step and the return so far, and is marked while
the robot is flipped (`dpa_sim.video.overlay`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from dpa_evaluator.evaluation import policy_actions
from dpa_learner.snapshot import PolicySnapshot
from dpa_msgs_py.records import EpisodeSummary
from dpa_sim.config import FlipOptions
from dpa_sim.morphology import Morphology
from dpa_sim.rendering import HEIGHT, WIDTH, FrameRenderer
from dpa_sim.robot_batch import RobotBatch
from dpa_sim.video import overlay


@dataclass
class RecordedEpisode:
    task: str
    frames: list[np.ndarray]  # one a step: the state each action was chosen in
    episode: EpisodeSummary
    fps: float  # the sim's: one frame per env-step


def record_episode(
    policy: PolicySnapshot,
    body: Morphology,
    seed: int,
    flip: FlipOptions,
    max_episode_steps: int,
    stochastic: bool = False,
    size: tuple[int, int] = (WIDTH, HEIGHT),
) -> RecordedEpisode:
    """One whole episode of `policy` on `body` from the reset of `seed`, rendered a frame a
    step; sampled actions (seeded from `seed`) with `stochastic`, else the mean."""
    sim = RobotBatch(body, num_envs=1, seed=seed, flip=flip, max_episode_steps=max_episode_steps)
    generator = torch.Generator().manual_seed(seed) if stochastic else None
    batch, _ = sim.reset()
    frames, ret, flipped = [], 0.0, False
    with FrameRenderer(sim.model, *size) as renderer:
        while True:
            lines = (f"{body.name}  step {len(frames)}", f"return {ret:8.1f}")
            frames.append(overlay(renderer.render(sim.data(0)), lines, flipped))
            batch, ended = sim.step(policy_actions(policy, batch.obs, body.name, generator))
            if ended:  # the sim has reset the env already: that state is the next episode's
                return RecordedEpisode(body.name, frames, ended[0], 1.0 / sim.dt)
            ret, flipped = ret + float(batch.reward[0]), bool(batch.flipped[0])
