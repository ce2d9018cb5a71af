"""`dpa bench update`: what one learner update costs, per update backend, plain PPO against
its two add-ons.

    {"bench": "update", "ms_per_update": {"eager": {"ppo": .., "anchor": .., "consolidation": ..},
     "compiled": {...}}, "speedup": {"ppo": .., ...}, "vs_ppo": {"eager": {...}, "compiled": {...}}}

* `ppo`: the update without an anchor (lambda 0);
* `anchor`: with one anchor and lambda 1, the DPA penalty;
* `consolidation`: Policy Consolidation with the config's cascade (the authors' 8 policies
  unless the config says otherwise).

All update the same rollout of the config's size (its envs x num_steps, the sim's
observation and action widths), from the same weights, on one torch thread as a run does,
once per backend (`dpa_learner.update_backend`; the compiled graphs are built before the
clock starts: a run builds them once). The cells alternate for `rounds` rounds and each
keeps its best, so a burst of load from elsewhere hits one round, not one cell. `speedup`:
eager's cost over compiled's per mode; `vs_ppo`: each mode's cost over plain PPO's on the
same backend, what an experiment's run time scales by, less the sim's share.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch

from dpa_bringup.run_plan import load_plan
from dpa_learner import update_backend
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


def _updater(learner: LearnerConfig, shape: BatchShape, mode: str, backend: str) -> Callable[[], None]:
    """One update of `mode` on `backend`, ready to time (its first call is made here)."""
    consolidation = dataclasses.replace(learner.consolidation, enabled=mode == "consolidation")
    config = dataclasses.replace(learner.ppo, update_backend=backend)
    ppo = PPO(shape.obs_dim, shape.act_dim, config, {"consolidation": consolidation})
    buffer = _rollout(ppo, learner.ppo.num_steps, shape.num_envs, seed=0)
    anchors = [ppo.snapshot()] if mode == "anchor" else []

    def update() -> None:
        ppo.update(buffer, anchors, lam=1.0)

    update()  # warm-up: first-call allocations (and compilations) are not the steady state
    return update


def _ms_per_update(update: Callable[[], None], updates: int) -> float:
    t0 = time.perf_counter()
    for _ in range(updates):
        update()
    return (time.perf_counter() - t0) / updates * 1000


def run(config: str | Path, rounds: int = 3, updates: int = 5) -> dict:
    plan = load_plan(config)
    sim, learner = plan.sim, plan.learner
    shape = SimSession(sim).current.batch.shape
    torch.set_num_threads(learner.torch_threads)
    modes = ("ppo", "anchor", "consolidation")
    backends = [name for name in update_backend.BACKENDS if update_backend.runs(name) == name]
    cells = {(b, m): _updater(learner, shape, m, b) for b in backends for m in modes}
    best: dict[tuple[str, str], float] = {}
    for _round in range(rounds):
        for cell, update in cells.items():
            best[cell] = min(best.get(cell, float("inf")), _ms_per_update(update, updates))
    eager, fast = update_backend.EAGER, update_backend.COMPILED
    result = {
        "bench": "update",
        "config": str(config),
        "rollout": sim.num_envs * learner.ppo.num_steps,
        "minibatches": learner.ppo.num_minibatches,
        "epochs": learner.ppo.update_epochs,
        "cascade_depth": learner.consolidation.depth,
        "ms_per_update": {b: {m: round(best[b, m], 1) for m in modes} for b in backends},
        "vs_ppo": {b: {m: round(best[b, m] / best[b, "ppo"], 2) for m in modes[1:]} for b in backends},
    }
    if fast in backends:
        result["speedup"] = {m: round(best[eager, m] / best[fast, m], 2) for m in modes}
        # The goal for Policy Consolidation: its fast update against the fast plain PPO.
        result["consolidation_vs_fast_ppo"] = round(best[fast, "consolidation"] / best[fast, "ppo"], 2)
    return result
