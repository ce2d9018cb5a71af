"""`dpa bench quality`: PPO on `vanilla` after 1M env-steps, over seeds (long: ~15 min a seed here).

Each seed is a `dpa train` run with no task switch (lambda has nothing to anchor to: plain
PPO); its score is the mean return of its last K finished episodes (K = anchor.good_window),
read from the last row of its metrics.jsonl. Seeds run two at a time, one per core.

    {"bench": "quality", "mean": .., "std": .., "per_seed": {..}, "reference_cleanrl": 1442}
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import tempfile
from pathlib import Path

from dpa_msgs_py import contract
from dpa_msgs_py.record_log import read_metrics

CLEANRL_HALFCHEETAH_1M = 1442.0  # ppo_continuous_action, HalfCheetah-v4, +- 46


def score(run_dir: Path) -> float:
    rows = read_metrics(run_dir / contract.METRICS_FILE)
    scored = [r.good_return_mean for r in rows if r.good_return_mean is not None]
    if not scored:
        raise RuntimeError(f"{run_dir}: no episode finished")
    return float(scored[-1])


def summarise(run_dirs: dict[int, Path]) -> dict:
    per_seed = {seed: score(d) for seed, d in run_dirs.items()}
    values = list(per_seed.values())
    return {
        "bench": "quality",
        "env_steps": 1_000_000,
        "mean": statistics.mean(values),
        "std": statistics.stdev(values) if len(values) > 1 else 0.0,
        "per_seed": per_seed,
        "reference_cleanrl": CLEANRL_HALFCHEETAH_1M,
        "goal": 1500.0,
    }


def run(config: str | Path, seeds: list[int], total_steps: int = 1_000_000, parallel: int = 2) -> dict:
    out = Path(tempfile.mkdtemp(prefix="dpa-bench-quality-"))
    dirs = {seed: out / f"seed{seed}" for seed in seeds}
    pending = list(seeds)
    while pending:
        group, pending = pending[:parallel], pending[parallel:]
        procs = [
            subprocess.Popen(
                [
                    sys.executable,
                    "-m",
                    "dpa_bringup.cli",
                    "train",
                    "--config",
                    str(config),
                    "--seed",
                    str(s),
                    "--total-steps",
                    str(total_steps),
                    "--switch-every",
                    "0",
                    "--out",
                    str(dirs[s]),
                    "--quiet",
                ]
            )
            for s in group
        ]
        for p in procs:
            if p.wait() != 0:
                raise RuntimeError(f"a training run failed; see {out}")
    return summarise(dirs)
