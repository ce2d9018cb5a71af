"""`dpa bench kernels`: what portable float kernels cost a training run, against native ones.

    {"bench": "kernels", "native_env_steps_per_s": .., "portable_env_steps_per_s": ..,
     "portable_vs_native": ..}

The same in-process run of the config (default: the paper protocol's experiment file),
shortened to `total_steps`, once with `float_kernels: native` and once with `portable`
(`dpa_runtime.float_kernels`). A process keeps the kernels it starts with, so each run is a
`dpa train` of its own. The rates are the median per-update rates (`bench.train.steady_rates`),
the steady state of a long run; the modes alternate for `rounds` rounds and each keeps its
best round, so a burst of load from elsewhere hits one round, not one mode.
"""

from __future__ import annotations

import subprocess
import tempfile
from pathlib import Path

import yaml

from dpa_bringup.bench.train import steady_rates
from dpa_msgs_py import contract
from dpa_runtime.float_kernels import MODES


def run(config: str | Path, total_steps: int = 65_536, rounds: int = 2) -> dict:
    out = Path(tempfile.mkdtemp(prefix="dpa-bench-kernels-"))
    doc = yaml.safe_load(Path(config).read_text()) or {}
    best: dict[str, float] = {}
    for round_ in range(rounds):
        for mode in MODES:
            doc.setdefault(contract.LEARNER_NODE.name, {}).setdefault("ros__parameters", {})[
                "float_kernels"
            ] = mode
            mode_config = out / f"{mode}.yaml"
            mode_config.write_text(yaml.safe_dump(doc, sort_keys=False))
            run_dir = out / f"{mode}-{round_}"
            command = ["dpa", "train", "--config", str(mode_config), "--total-steps", str(total_steps)]
            done = subprocess.run(
                [*command, "--out", str(run_dir), "--quiet"], capture_output=True, text=True
            )
            if done.returncode != 0:
                raise RuntimeError(f"the {mode} run failed: {done.stderr[-1000:]}")
            best[mode] = max(best.get(mode, 0.0), steady_rates(run_dir)[0])
    return {
        "bench": "kernels",
        "config": str(config),
        "total_steps": total_steps,
        "rounds": rounds,
        "native_env_steps_per_s": round(best["native"], 1),
        "portable_env_steps_per_s": round(best["portable"], 1),
        "portable_vs_native": best["portable"] / best["native"],
    }
