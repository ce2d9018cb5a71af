"""`dpa bench update`: what one learner update costs, plain PPO against its two add-ons.

    {"bench": "update", "ms_per_update": {"ppo": .., "anchor": .., "consolidation": ..},
     "vs_ppo": {"anchor": .., "consolidation": ..}}

* `ppo`: the update without an anchor (lambda 0);
* `anchor`: with one anchor and lambda 1, the DPA penalty;
* `consolidation`: Policy Consolidation with the config's cascade (the authors' 8 policies
  unless the config says otherwise).

All three update the same rollout of the config's size (its envs x num_steps, the sim's
observation and action widths), from the same weights, on one torch thread as a run does.
The modes alternate for `rounds` rounds and each keeps its best, so a burst of load from
elsewhere hits one round, not one mode. `vs_ppo` is each cost over plain PPO's: what an
experiment's run time scales by, less the sim's share, which does not change.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

import numpy as np
import torch

from dpa_bringup.run_plan import load_plan
from dpa_learner.config import LearnerConfig
from dpa_learner.ppo import PPO
from dpa_learner.rollout_buffer import RolloutBuffer
from dpa_msgs_py.records import BatchShape
from dpa_sim.sim_session import SimSession


def _rollout(ppo: PPO, num_steps: int, num_envs: int, seed: int) -> RolloutBuffer:
    """A rollout of random observations, the policy's own actions and a random reward."""
    rng, generator = np.random.default_rng(seed), torch.Generator().manual_seed(seed)
    buffer = RolloutBuffer(num_steps, num_envs, ppo.policy.obs_dim, ppo.policy.act_dim)
    no = np.zeros(num_envs, dtype=bool)
    for _ in range(num_steps):
        obs = rng.normal(size=(num_envs, ppo.policy.obs_dim))
        actions, log_probs, values = ppo.policy.act(obs, generator)
        buffer.add(obs, actions, log_probs, values, rng.normal(size=num_envs), no, no, values)
    buffer.compute_advantages(np.zeros(num_envs), ppo.config.gamma, ppo.config.gae_lambda)
    return buffer


def _ms_per_update(learner: LearnerConfig, shape: BatchShape, mode: str, updates: int) -> float:
    consolidation = dataclasses.replace(learner.consolidation, enabled=mode == "consolidation")
    ppo = PPO(shape.obs_dim, shape.act_dim, learner.ppo, {"consolidation": consolidation})
    buffer = _rollout(ppo, learner.ppo.num_steps, shape.num_envs, seed=0)
    anchors = [ppo.snapshot()] if mode == "anchor" else []
    ppo.update(buffer, anchors, lam=1.0)  # warm-up: first-call allocations are not the steady state
    t0 = time.perf_counter()
    for _ in range(updates):
        ppo.update(buffer, anchors, lam=1.0)
    return (time.perf_counter() - t0) / updates * 1000


def run(config: str | Path, rounds: int = 3, updates: int = 5) -> dict:
    plan = load_plan(config)
    sim, learner = plan.sim, plan.learner
    shape = SimSession(sim).current.batch.shape
    torch.set_num_threads(learner.torch_threads)
    best: dict[str, float] = {}
    modes = ("ppo", "anchor", "consolidation")
    for _round in range(rounds):
        for mode in modes:
            ms = _ms_per_update(learner, shape, mode, updates)
            best[mode] = min(best.get(mode, float("inf")), ms)
    return {
        "bench": "update",
        "config": str(config),
        "rollout": sim.num_envs * learner.ppo.num_steps,
        "minibatches": learner.ppo.num_minibatches,
        "epochs": learner.ppo.update_epochs,
        "cascade_depth": learner.consolidation.depth,
        "ms_per_update": {mode: round(best[mode], 1) for mode in modes},
        "vs_ppo": {mode: round(best[mode] / best["ppo"], 2) for mode in modes[1:]},
    }
