"""Evaluate one policy on every task's body: the evaluator's ROS-free core.

For each task, `eval_episodes` cheetahs of that body run one whole episode each, side by side,
with the deterministic policy (the mean action, clipped to [-1, 1]) and, when asked, the
sampled one. The episodes are seeded from (run seed, evaluation index, task), so the same
policy message always gives the same numbers, whatever process evaluates it.
"""

from __future__ import annotations

import zlib

import numpy as np
import torch

from dpa_evaluator.config import EvaluatorConfig
from dpa_learner.snapshot import PolicySnapshot
from dpa_msgs_py.records import EpisodeSummary, EvalResult, PolicyWeights
from dpa_sim.morphology import resolve_morphologies
from dpa_sim.robot_batch import RobotBatch


def episode_seed(run_seed: int, eval_index: int, task: str) -> int:
    """The seed of one evaluation's episodes on one task (stable across processes and runs)."""
    words = np.random.SeedSequence([run_seed, eval_index, zlib.crc32(task.encode())]).generate_state(1)
    return int(words[0] % 2**31)


def snapshot_of(weights: PolicyWeights) -> PolicySnapshot:
    """The policy of a message (raises ValueError when its tensors are no actor-critic's)."""
    state = {name: torch.from_numpy(np.array(t)) for name, t in weights.tensors.items()}
    try:
        return PolicySnapshot.from_state_dict(state)
    except (RuntimeError, KeyError, IndexError) as err:
        raise ValueError(f"the tensors are not an actor-critic's: {err}") from None


def policy_actions(
    policy: PolicySnapshot, obs: np.ndarray, task: str, generator: torch.Generator | None
) -> np.ndarray:
    """The evaluated actions of one batch: the mean (deterministic), or sampled with
    `generator`; clipped to [-1, 1]. A policy that sees the task is told `task`."""
    obs = policy.policy.with_task(obs, task)
    if generator is None:
        actions = policy.distribution(torch.as_tensor(obs, dtype=torch.float32)).mean.numpy()
    else:
        actions = policy.policy.sample(obs, generator).actions.numpy()  # no values needed
    if not np.all(np.isfinite(actions)):  # weights that overflow, a normaliser with no variance
        raise ValueError("the policy's actions are NaN or Inf")
    return np.clip(actions, -1.0, 1.0).astype(np.float64)


def run_episodes(
    policy: PolicySnapshot, sim: RobotBatch, generator: torch.Generator | None, task: str
) -> list[EpisodeSummary]:
    """One whole episode per env (the first one each env finishes) of `task` (a policy that
    sees the task is told it); sampled when `generator`."""
    batch, _ = sim.reset()
    first: dict[int, EpisodeSummary] = {}
    while len(first) < sim.num_envs:
        batch, ended = sim.step(policy_actions(policy, batch.obs, task, generator))
        for episode in ended:
            first.setdefault(episode.env, episode)
    return [first[i] for i in range(sim.num_envs)]


def evaluate_policy(weights: PolicyWeights, config: EvaluatorConfig) -> list[EvalResult]:
    """One EvalResult per task (and per mode: deterministic first, then stochastic when asked)."""
    policy = snapshot_of(weights)
    bodies = resolve_morphologies(config.tasks, config.morphology_file, config.robot)
    results = []
    for task, body in bodies.items():
        seed = episode_seed(weights.seed, weights.eval_index, task)
        for deterministic in (True, False) if config.stochastic else (True,):
            sim = RobotBatch(
                body,
                num_envs=config.eval_episodes,
                seed=seed,
                flip=config.flip,
                max_episode_steps=config.max_episode_steps,
            )
            if (policy.policy.obs_dim, policy.policy.act_dim) != (sim.obs_dim, sim.act_dim):
                raise ValueError(
                    f"a policy for {policy.policy.obs_dim} observations and {policy.policy.act_dim} "
                    f"actions, the body of {task} has {sim.obs_dim} and {sim.act_dim}"
                )
            generator = None if deterministic else torch.Generator().manual_seed(seed)
            episodes = run_episodes(policy, sim, generator, task)
            returns = np.array([e.episode_return for e in episodes])
            results.append(
                EvalResult(
                    eval_index=weights.eval_index,
                    env_steps=weights.env_steps,
                    update=weights.update,
                    trained_task=weights.task,
                    task=task,
                    deterministic=deterministic,
                    episodes=len(episodes),
                    return_mean=float(returns.mean()),
                    return_std=float(returns.std()),
                    return_min=float(returns.min()),
                    return_max=float(returns.max()),
                    unshaped_return_mean=float(np.mean([e.unshaped_return for e in episodes])),
                    flipped_share=float(np.mean([e.flipped for e in episodes])),
                )
            )
    return results
