"""`dpa bench train`: the same training run in-process and through sim_node + learner_node.

    {"bench": "train", "ros_env_steps_per_s": .., "inprocess_env_steps_per_s": .., "ros_vs_inprocess": ..}

The config (default: the paper protocol's experiment file) is shortened to `total_steps`.
The rates are the median of the per-update rates in metrics.jsonl: the steady state, which
is what a 20M-step run sees. The ROS run also pays a start-up of a few seconds (two Python
processes importing torch and rclpy, DDS discovery) that is nothing in an hour-long run but
a large share of a benchmark-sized one, so the whole-run rates (env-steps over wall time,
start-up included) are reported beside them, under `with_startup`. The two modes
alternate for `rounds` rounds and each keeps its best round, so a burst of load from
elsewhere on a shared machine hits one round, not one mode. Each round also times the bare
physics of one core (`bench.sim.bare_rate`): `ros_vs_bare` is the ROS rate as a share of
it, a figure that carries over between machines of different speeds.

`side_by_side`: two in-process trials at once, one per core, as `dpa sweep --max-parallel 2`
runs them (seeds s and s + 1): their steady rates summed, and that sum as a share of the bare
single-core rate (`vs_bare`), what a 2-core machine's sweeps get out of it.
"""

from __future__ import annotations

import dataclasses
import statistics
import subprocess
import tempfile
import time
from pathlib import Path

import yaml

from dpa_bringup.bench.sim import bare_rate
from dpa_bringup.run_plan import RunOverrides, load_plan, override, read_experiment
from dpa_bringup.train import train_in_process, train_with_ros
from dpa_msgs_py import contract
from dpa_msgs_py.record_log import read_metrics

PAPER_STEPS = 20_000_000


def steady_rates(run_dir: Path) -> tuple[float, float]:
    """(median per-update rate, env-steps / wall time from the first update to the last): the
    second counts every pause between updates too, such as the evaluator taking a core."""
    rows = read_metrics(run_dir / contract.METRICS_FILE)
    median = statistics.median([r.env_steps_per_s for r in rows][1:] or [r.env_steps_per_s for r in rows])
    first, last = rows[0], rows[-1]
    mean = (
        (last.env_steps - first.env_steps) / max(last.wall_s - first.wall_s, 1e-9)
        if len(rows) > 1
        else median
    )
    return median, mean


def _side_by_side(config: str | Path, overrides: RunOverrides, seed: int, out: Path) -> float:
    """The summed steady rates of two in-process `dpa train` runs at once (seeds s, s + 1)."""
    experiment = out / "experiment.yaml"
    experiment.parent.mkdir(parents=True)
    doc = override(read_experiment(config), overrides)
    experiment.write_text(yaml.safe_dump(doc, sort_keys=False))
    runs = [out / f"seed-{seed + i}" for i in range(2)]
    trains = [
        subprocess.Popen(
            [
                "dpa",
                "train",
                "--config",
                str(experiment),
                "--seed",
                str(seed + i),
                "--out",
                str(run),
                "--quiet",
            ],
            stdout=subprocess.DEVNULL,
        )
        for i, run in enumerate(runs)
    ]
    if any(train.wait() != 0 for train in trains):
        raise RuntimeError(f"a side-by-side run failed; see {out}")
    return sum(steady_rates(run)[0] for run in runs)


def run(config: str | Path, total_steps: int = 65_536, rounds: int = 2, eval_every: int = 50_000) -> dict:
    """In-process and ROS without evaluation, and ROS with the evaluator at `eval_every`."""
    overrides = RunOverrides(total_steps=total_steps, switch_every=total_steps // 2)
    plan = load_plan(config, overrides)
    sim, learner = plan.sim, plan.learner
    plain = dataclasses.replace(plan, learner=dataclasses.replace(learner, eval_every=0))
    evaluated = dataclasses.replace(plan, learner=dataclasses.replace(learner, eval_every=eval_every))
    modes = (
        ("inprocess", train_in_process, plain),
        ("ros", train_with_ros, plain),
        ("ros_eval", train_with_ros, evaluated),
    )
    out = Path(tempfile.mkdtemp(prefix="dpa-bench-train-"))
    best: dict[str, float] = {}
    for round_ in range(rounds):
        best["bare"] = max(best.get("bare", 0.0), bare_rate(seconds=3.0))
        unevaluated = dataclasses.replace(overrides, setting={contract.LEARNER_NODE.name: {"eval_every": 0}})
        pair = _side_by_side(config, unevaluated, learner.ppo.seed, out / f"pair-{round_}")
        best["side_by_side"] = max(best.get("side_by_side", 0.0), pair)
        for name, train, run_plan in modes:
            run_dir = out / f"{name}-{round_}"
            t0 = time.monotonic()
            if train(run_plan, run_dir, progress=False) != 0:
                raise RuntimeError(f"the {name} run failed; see {run_dir}")
            rates = {name: total_steps / (time.monotonic() - t0)}
            rates[f"steady_{name}"], rates[f"mean_{name}"] = steady_rates(run_dir)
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
        "bare_env_steps_per_s": round(best["bare"], 1),
        "ros_vs_bare": best["steady_ros"] / best["bare"],
        "paper_protocol_hours_ros": PAPER_STEPS / best["steady_ros"] / 3600,
        "side_by_side": {
            "env_steps_per_s": round(best["side_by_side"], 1),
            "vs_bare": best["side_by_side"] / best["bare"],
        },
        # The evaluator's cost: the first-to-last-update rates, which include its pauses.
        "evaluation": {
            "eval_every": eval_every,
            "ros_env_steps_per_s": round(best["mean_ros"], 1),
            "ros_eval_env_steps_per_s": round(best["mean_ros_eval"], 1),
            "slowdown": 1.0 - best["mean_ros_eval"] / best["mean_ros"],
        },
        "with_startup": {
            "ros_env_steps_per_s": round(best["ros"], 1),
            "inprocess_env_steps_per_s": round(best["inprocess"], 1),
            "ros_vs_inprocess": best["ros"] / best["inprocess"],
        },
        "goals": {"ros_vs_inprocess": 0.9, "ros_vs_bare": 0.45, "side_by_side_vs_bare": 0.9},
    }
