"""`dpa bench train`: the same training run in-process and through sim_node + learner_node.

    {"bench": "train", "ros_env_steps_per_s": .., "inprocess_env_steps_per_s": .., "ros_vs_inprocess": ..}

The config (default: the paper protocol's experiment file) is shortened to `total_steps`.
The rates are the median of the per-update rates in metrics.jsonl: the steady state, which
is what a 20M-step run sees. The ROS run also pays a start-up of a few seconds (two Python
processes importing torch and rclpy, DDS discovery) that is nothing in an hour-long run but
a large share of a benchmark-sized one, so the whole-run rates (env-steps over wall time,
start-up included) are reported beside them, under `with_startup`. The two modes
alternate for `rounds` rounds and each keeps its best round, so a burst of load from
elsewhere on a shared machine hits one round, not one mode.
"""

from __future__ import annotations

import json
import statistics
import tempfile
import time
from pathlib import Path

from dpa_bringup.train import TrainOverrides, load_run_config, train_in_process, train_with_ros

PAPER_STEPS = 20_000_000
DEFAULT_CONFIG = "config/experiments/paper_halfcheetah.yaml"


def run(config: str | Path = DEFAULT_CONFIG, total_steps: int = 65_536, rounds: int = 2) -> dict:
    sim, learner = load_run_config(config, TrainOverrides(total_steps=total_steps, switch_every=total_steps // 2))
    out = Path(tempfile.mkdtemp(prefix="dpa-bench-train-"))
    best: dict[str, float] = {}
    for round_ in range(rounds):
        for name, train in (("inprocess", train_in_process), ("ros", train_with_ros)):
            run_dir = out / f"{name}-{round_}"
            t0 = time.monotonic()
            if train(sim, learner, run_dir, progress=False) != 0:
                raise RuntimeError(f"the {name} run failed; see {run_dir}")
            rates = {name: total_steps / (time.monotonic() - t0)}
            rows = (run_dir / "metrics.jsonl").read_text().splitlines()
            per_update = [json.loads(line)["env_steps_per_s"] for line in rows]
            rates[f"steady_{name}"] = statistics.median(per_update[1:] or per_update)
            for key, rate in rates.items():
                best[key] = max(best.get(key, 0.0), rate)
    return {
        "bench": "train",
        "config": str(config),
        "total_steps": total_steps,
        "rounds": rounds,
        "num_envs": sim.num_envs,
        "minibatches": learner.ppo.num_minibatches,
        "physics_threads": sim.physics_threads,
        "ros_env_steps_per_s": round(best["steady_ros"], 1),
        "inprocess_env_steps_per_s": round(best["steady_inprocess"], 1),
        "ros_vs_inprocess": best["steady_ros"] / best["steady_inprocess"],
        "paper_protocol_hours_ros": PAPER_STEPS / best["steady_ros"] / 3600,
        "with_startup": {
            "ros_env_steps_per_s": round(best["ros"], 1),
            "inprocess_env_steps_per_s": round(best["inprocess"], 1),
            "ros_vs_inprocess": best["ros"] / best["inprocess"],
        },
        "goals": {"ros_vs_inprocess": 0.8, "paper_protocol_hours_ros": 1.0},
    }
