"""`dpa bench sim`: env-steps/s of Gymnasium, the batch core, and sim_node over ROS.

All figures are measured side by side in one run and reported as ratios as well as
absolute rates (the machines are noisy; ratios drift less). Each rate is the best of
`rounds` interleaved measurements.

    {"bench": "sim", "core_vs_gymnasium": .., "ros_vs_core_n16": .., ...}
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from collections.abc import Callable

import gymnasium
import numpy as np

import dpa_sim  # noqa: F401  (registers the Gymnasium envs)
from dpa_bringup.node_process import NodeProcess, pick_domain_id, ros_args
from dpa_msgs_py.contract import SIM_NODE
from dpa_sim.cheetah_batch import CheetahBatch
from dpa_sim.morphology import PRESETS

SIZES = (1, 16, 64)


def _rate(run: Callable[[], int], seconds: float) -> float:
    """env-steps/s of repeated `run()` calls (each returns the env-steps it did)."""
    steps, t0 = 0, time.perf_counter()
    while time.perf_counter() - t0 < seconds:
        steps += run()
    return steps / (time.perf_counter() - t0)


def gymnasium_rate(seconds: float) -> float:
    env = gymnasium.make("HalfCheetah-v5")
    env.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, size=(1000, 6)).astype(np.float32)

    def run() -> int:
        for a in actions[:100]:
            _, _, terminated, truncated, _ = env.step(a)
            if terminated or truncated:
                env.reset()
        return 100

    return _rate(run, seconds)


def core_rate(num_envs: int, seconds: float) -> float:
    core = CheetahBatch(PRESETS["vanilla"], num_envs=num_envs, seed=0)
    core.reset()
    actions = np.random.default_rng(0).uniform(-1, 1, size=(16, num_envs, 6))

    def run() -> int:
        for a in actions:
            core.step(a)
        return 16 * num_envs

    return _rate(run, seconds)


def ros_rate(num_envs: int, batches: int, log_dir: str) -> float:
    """sim_node (lockstep) + lockstep_driver, each its own process, on a fresh domain."""
    domain = pick_domain_id(salt=num_envs)
    sim = NodeProcess(SIM_NODE.module, domain, ros_args({"num_envs": num_envs}), log_dir, f"sim_n{num_envs}")
    driver = NodeProcess(
        "dpa_bringup.lockstep_driver",
        domain,
        ros_args({"max_batches": batches, "action": "random"}),
        log_dir,
        f"driver_n{num_envs}",
    )
    try:
        driver.proc.wait(timeout=120)
        lines = [ln for ln in driver.log_path.read_text().splitlines() if ln.startswith("{")]
        if not lines:
            raise RuntimeError(f"driver printed no result:\n{driver.log_tail()}\n--- sim:\n{sim.log_tail()}")
        return float(json.loads(lines[-1])["env_steps_per_s"])
    finally:
        driver.stop()
        sim.stop()


def run(seconds: float = 2.0, rounds: int = 2, ros_batches: int = 1500) -> dict:
    log_dir = tempfile.mkdtemp(prefix="dpa-bench-sim-")
    cwd = os.getcwd()
    os.chdir(log_dir)  # Gymnasium's XML makes MuJoCo write MUJOCO_LOG.TXT into the cwd
    try:
        best: dict[str, float] = {}
        for _ in range(rounds):
            figures = {"gymnasium": gymnasium_rate(seconds)}
            figures.update({f"core_n{n}": core_rate(n, seconds) for n in SIZES})
            figures.update(
                {
                    f"ros_n{n}": ros_rate(n, ros_batches if n < 64 else ros_batches // 3, log_dir)
                    for n in SIZES
                }
            )
            for key, value in figures.items():
                best[key] = max(best.get(key, 0.0), value)
    finally:
        os.chdir(cwd)
    result: dict = {"bench": "sim", "core_vs_gymnasium": best["core_n16"] / best["gymnasium"]}
    result.update({f"ros_vs_core_n{n}": best[f"ros_n{n}"] / best[f"core_n{n}"] for n in SIZES})
    result.update({f"core_n{n}_vs_gymnasium": best[f"core_n{n}"] / best["gymnasium"] for n in SIZES})
    result["env_steps_per_s"] = {k: round(v, 1) for k, v in best.items()}
    result["goals"] = {"core_vs_gymnasium": 2.0, "ros_vs_core_n16": 0.7}
    return result
