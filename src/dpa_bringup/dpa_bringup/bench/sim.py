"""`dpa bench sim`: env-steps/s of Gymnasium, the batch core, and sim_node over ROS.

All figures are measured side by side in one run and reported as ratios as well as
absolute rates (the machines are noisy; ratios drift less). Each rate is the best of
`rounds` interleaved measurements. The yardstick is `bare`: `mj_step(m, d, nstep=5)` over
64 MjData in a plain loop on one core, the physics limit per core of any machine. At 64 envs
the core and sim_node are also measured with one physics thread per core (`_all_cores`).

    {"bench": "sim", "core_n64_all_cores_vs_bare": .., "ros_vs_core_n64_all_cores": .., ...}
"""

from __future__ import annotations

import json
import os
import statistics
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium
import mujoco
import numpy as np

import dpa_sim  # noqa: F401  (registers the Gymnasium envs)
from dpa_bringup.node_process import NodeProcess, pick_domain_id, ros_args
from dpa_msgs_py.contract import SIM_NODE
from dpa_runtime.state_file import previous_of
from dpa_sim.morphology import build_model, shipped
from dpa_sim.robot_batch import RobotBatch
from dpa_sim.robots import ROBOTS

SIZES = (1, 16, 64)
CAMERA_HZ = 5.0  # the camera's cost is measured at this rate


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


def bare_rate(seconds: float, num_envs: int = 64) -> float:
    """The physics alone: one HalfCheetah env-step (mj_step of its frame-skip substeps) per MjData
    in a plain loop, one thread, no observations, rewards or resets. Every other rate of the
    benchmarks is also given as a share of this one."""
    model, frame_skip = build_model(shipped("vanilla")), ROBOTS["halfcheetah"].frame_skip
    datas = [mujoco.MjData(model) for _ in range(num_envs)]
    rng = np.random.default_rng(0)
    for d in datas:
        d.ctrl[:] = rng.uniform(-1, 1, model.nu)  # a running gait's worth of contacts

    def run() -> int:
        for d in datas:
            mujoco.mj_step(model, d, nstep=frame_skip)
        return num_envs

    return _rate(run, seconds)


def all_cores() -> int:
    return len(os.sched_getaffinity(0))


def core_rate(num_envs: int, seconds: float, physics_threads: int = 1) -> float:
    core = RobotBatch(shipped("vanilla"), num_envs=num_envs, seed=0, physics_threads=physics_threads)
    core.reset()
    actions = np.random.default_rng(0).uniform(-1, 1, size=(16, num_envs, 6))

    def run() -> int:
        for a in actions:
            core.step(a)
        return 16 * num_envs

    return _rate(run, seconds)


def ros_rate(
    num_envs: int,
    batches: int,
    log_dir: str,
    physics_threads: int = 1,
    camera_hz: float = 0.0,
    progress_file: bool = False,
) -> float:
    """sim_node (lockstep) + lockstep_driver, each its own process, on a fresh domain; with
    `camera_hz`, the sim's camera renders and publishes beside the stepping; with
    `progress_file`, the sim writes its progress file before every batch, as under `dpa up`."""
    domain = pick_domain_id(salt=num_envs + 100 * physics_threads + int(camera_hz) + 7 * progress_file)
    params = {"num_envs": num_envs, "physics_threads": physics_threads, "camera_hz": camera_hz}
    name = f"sim_n{num_envs}_t{physics_threads}" + (f"_camera{camera_hz:g}" if camera_hz else "")
    if progress_file:
        name += "_progress"
        progress = Path(log_dir) / f"{name}.json"
        for stale in (progress, previous_of(progress)):  # a fresh run, not one that resumes
            stale.unlink(missing_ok=True)
        params["progress_file"] = str(progress)
    sim = NodeProcess(SIM_NODE.module, domain, ros_args(params), log_dir, name)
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


def paired_ratio(log_dir: str, cores: int, batches: int, pairs: int = 4, **setting) -> float:
    """The paper config's lockstep rate with `setting` (ros_rate's keywords) over without: the
    median of `pairs` runs side by side, in alternating order (the rate drifts by a quarter
    within minutes on a shared machine; a pair's two runs see the same drift)."""
    ratios = []
    for k in range(pairs):
        order = (True, False) if k % 2 else (False, True)
        rates = {on: ros_rate(64, batches, log_dir, cores, **(setting if on else {})) for on in order}
        ratios.append(rates[True] / rates[False])
    return statistics.median(ratios)


def run(seconds: float = 2.0, rounds: int = 2, ros_batches: int = 1500) -> dict:
    log_dir = tempfile.mkdtemp(prefix="dpa-bench-sim-")
    cwd = os.getcwd()
    os.chdir(log_dir)  # Gymnasium's XML makes MuJoCo write MUJOCO_LOG.TXT into the cwd
    try:
        best: dict[str, float] = {}
        cores = all_cores()
        for _ in range(rounds):
            figures = {"bare": bare_rate(seconds), "gymnasium": gymnasium_rate(seconds)}
            figures.update({f"core_n{n}": core_rate(n, seconds) for n in SIZES})
            figures["core_n64_all_cores"] = core_rate(64, seconds, cores)
            figures.update(
                {
                    f"ros_n{n}": ros_rate(n, ros_batches if n < 64 else ros_batches // 3, log_dir)
                    for n in SIZES
                }
            )
            figures["ros_n64_all_cores"] = ros_rate(64, ros_batches // 3, log_dir, cores)
            for key, value in figures.items():
                best[key] = max(best.get(key, 0.0), value)
    finally:
        os.chdir(cwd)
    result: dict = {"bench": "sim", "core_vs_gymnasium": best["core_n16"] / best["gymnasium"]}
    result.update({f"ros_vs_core_n{n}": best[f"ros_n{n}"] / best[f"core_n{n}"] for n in SIZES})
    result.update({f"core_n{n}_vs_gymnasium": best[f"core_n{n}"] / best["gymnasium"] for n in SIZES})
    result["core_n64_all_cores_vs_bare"] = best["core_n64_all_cores"] / best["bare"]
    result["ros_vs_core_n64_all_cores"] = best["ros_n64_all_cores"] / best["core_n64_all_cores"]
    result["camera_vs_off"] = paired_ratio(log_dir, cores, ros_batches, camera_hz=CAMERA_HZ)
    result["progress_file_vs_off"] = paired_ratio(log_dir, cores, ros_batches, progress_file=True)
    result["camera_hz"] = CAMERA_HZ
    result["cores"] = cores
    result["env_steps_per_s"] = {k: round(v, 1) for k, v in best.items()}
    result["goals"] = {
        "core_vs_gymnasium": 2.0,
        "ros_vs_core_n16": 0.7,
        "core_n64_all_cores_vs_bare": 1.7,
        "ros_vs_core_n64_all_cores": 0.85,
        "camera_vs_off": 0.95,
        "progress_file_vs_off": 0.95,
    }
    return result
