"""`dpa bench train`: the same training run in-process and through sim_node + learner_node.

    {"bench": "train", "ros_env_steps_per_s": .., "inprocess_env_steps_per_s": .., "ros_vs_inprocess": ..}

Rates are whole-run env-steps over wall time (start-up included), measured one after the
other in one call on the shipped config (config/learner.yaml), shortened to `total_steps`;
`steady_*` is the median of the per-update rates in metrics.jsonl (start-up left out).
"""

from __future__ import annotations

import json
import statistics
import tempfile
import time
from pathlib import Path

from dpa_bringup.train import TrainOverrides, load_run_config, train_in_process, train_with_ros

PAPER_STEPS = 20_000_000


def run(config: str | Path, total_steps: int = 32_768) -> dict:
    sim, learner = load_run_config(config, TrainOverrides(total_steps=total_steps, switch_every=total_steps // 2))
    out = Path(tempfile.mkdtemp(prefix="dpa-bench-train-"))
    rates = {}
    for name, train in (("inprocess", train_in_process), ("ros", train_with_ros)):
        t0 = time.monotonic()
        if train(sim, learner, out / name, progress=False) != 0:
            raise RuntimeError(f"the {name} run failed; see {out / name}")
        rates[name] = total_steps / (time.monotonic() - t0)
        per_update = [json.loads(line)["env_steps_per_s"] for line in (out / name / "metrics.jsonl").read_text().splitlines()]
        rates[f"steady_{name}"] = statistics.median(per_update[1:] or per_update)
    return {
        "bench": "train",
        "total_steps": total_steps,
        "num_envs": sim.num_envs,
        "ros_env_steps_per_s": round(rates["ros"], 1),
        "inprocess_env_steps_per_s": round(rates["inprocess"], 1),
        "ros_vs_inprocess": rates["ros"] / rates["inprocess"],
        "steady_ros_env_steps_per_s": round(rates["steady_ros"], 1),
        "steady_inprocess_env_steps_per_s": round(rates["steady_inprocess"], 1),
        "steady_ros_vs_inprocess": rates["steady_ros"] / rates["steady_inprocess"],
        "paper_protocol_hours_ros": PAPER_STEPS / rates["steady_ros"] / 3600,
        "goals": {"ros_vs_inprocess": 0.8, "paper_protocol_hours_ros": 1.0},
    }
