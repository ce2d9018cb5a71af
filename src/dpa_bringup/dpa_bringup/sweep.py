"""`dpa sweep`: one experiment over seeds x anchor weights, then a summary across the runs.

    dpa sweep --config config/experiments/paper_halfcheetah.yaml --out runs/paper

The experiment file's `dpa_sweep` section names the seeds and the lambdas (flags override
them). Every run is a `dpa up` of its own (its own ROS domain, bag and report) under
OUT/lam-<lambda>/seed-<seed>/; the runs go one after the other, since a run keeps both cores
busy. At the end, per lambda, the runs' bags are analysed together (mean and spread across
seeds: OUT/lam-<lambda>/report/), and OUT/sweep.md / sweep.json put the settings side by side.
"""

from __future__ import annotations

import json
import statistics
import sys
from dataclasses import dataclass
from pathlib import Path

import yaml

from dpa_analysis import analyse_bags, write_report
from dpa_analysis.report import to_json
from dpa_bringup.up import run_up
from dpa_msgs_py import contract
from dpa_msgs_py.params import ConfigError, load_params, option

SWEEP_SECTION = "dpa_sweep"


@dataclass
class SweepConfig:
    seeds: list[int] = option([1, 2, 3], "a run per seed (the sim's and PPO's seed) and lambda")
    lambdas: list[float] = option([0.0, 0.1, 1.0, 10.0], "anchor weights lambda0 to compare (0: plain PPO)")

    def validate(self) -> None:
        if not self.seeds or not self.lambdas:
            raise ValueError("seeds and lambdas must not be empty")
        if any(lam < 0 for lam in self.lambdas):
            raise ValueError(f"lambdas must be >= 0, got {self.lambdas}")


@dataclass
class RunOverrides:
    seed: int
    lam: float
    total_steps: int | None = None
    switch_every: int | None = None


def _params(doc: dict, node: str) -> dict:
    return doc.setdefault(node, {}).setdefault("ros__parameters", {})


def derive_experiment(doc: dict, o: RunOverrides) -> dict:
    """The experiment file of one run: the sweep's file with this run's seed and lambda."""
    doc = yaml.safe_load(yaml.safe_dump(doc))  # a deep copy of plain data
    doc.pop(SWEEP_SECTION, None)
    sim, learner = _params(doc, contract.SIM_NODE.name), _params(doc, contract.LEARNER_NODE.name)
    sim["seed"] = o.seed
    learner.setdefault("ppo", {})["seed"] = o.seed
    learner.setdefault("anchor", {})["lam"] = float(o.lam)
    if o.total_steps is not None:
        learner["total_env_steps"] = o.total_steps
    if o.switch_every is not None:
        sim["switch_every"] = o.switch_every
    return doc


def setting_name(lam: float) -> str:
    return f"lam-{lam:g}"


def _say(text: str) -> None:
    print(f"[dpa sweep] {text}", flush=True)


def run_sweep(
    config: str | Path,
    out: str | Path,
    seeds: list[int] | None = None,
    lambdas: list[float] | None = None,
    total_steps: int | None = None,
    switch_every: int | None = None,
) -> int:
    config, out = Path(config), Path(out)
    try:
        sweep = load_params(SweepConfig, config, SWEEP_SECTION)
        sweep.seeds = seeds or sweep.seeds
        sweep.lambdas = lambdas if lambdas is not None else sweep.lambdas
        sweep.validate()
        doc = yaml.safe_load(config.read_text())
    except (ConfigError, ValueError, OSError, yaml.YAMLError) as err:
        print(f"dpa sweep: {err}", file=sys.stderr)
        return 2
    failed: list[str] = []
    runs = [(lam, seed) for lam in sweep.lambdas for seed in sweep.seeds]
    for n, (lam, seed) in enumerate(runs, 1):
        run_dir = out / setting_name(lam) / f"seed-{seed}"
        run_dir.mkdir(parents=True, exist_ok=True)
        experiment = run_dir.parent / f"seed-{seed}.yaml"
        experiment.write_text(
            yaml.safe_dump(
                derive_experiment(doc, RunOverrides(seed, lam, total_steps, switch_every)), sort_keys=False
            )
        )
        _say(f"run {n}/{len(runs)}: lambda {lam:g}, seed {seed} -> {run_dir}")
        if run_up(experiment, run_dir) != 0:
            failed.append(str(run_dir))
    summary = summarise_sweep(out, sweep)
    (out / "sweep.json").write_text(json.dumps(summary, indent=2) + "\n")
    (out / "sweep.md").write_text(sweep_markdown(summary))
    _say(f"summary: {out / 'sweep.md'} (and sweep.json); per setting: {out}/lam-*/report/")
    if failed:
        _say(f"{len(failed)} run(s) failed: {failed}")
    return 1 if failed else 0


def summarise_sweep(out: Path, sweep: SweepConfig) -> dict:
    """Per lambda: the across-seed analysis of its runs' bags (and its report folder)."""
    settings = {}
    for lam in sweep.lambdas:
        bags = [out / setting_name(lam) / f"seed-{s}" / "bag" for s in sweep.seeds]
        bags = [b for b in bags if b.exists()]
        if not bags:
            continue
        report = out / setting_name(lam) / "report"
        analysis = analyse_bags(bags, names=[b.parent.name for b in bags])  # each bag is read once
        write_report(analysis, report)
        result = to_json(analysis)
        settings[setting_name(lam)] = {
            "lambda": lam,
            "runs": len(bags),
            "report": str(report),
            "across_runs": result.get("across_runs"),
            "runs_summary": [_headline(r) for r in result["runs"]],
        }
    return {"bench": "sweep", "settings": settings}


def _headline(run: dict) -> dict:
    """The few numbers of a run that the sweep table shows."""
    last = {}
    for block in run["blocks"]:
        last[block["task"]] = block["return_last_mean"]
    return {
        "name": run["name"],
        "final_return_per_task": last,
        "forgetting_per_task": run["forgetting_per_task"],
        "flipped_share": run["flips"]["flipped_share"],
    }


def _across_seeds(heads: list[dict], key: str, task: str) -> str:
    """'task mean +- sd' of one per-task metric over the runs that have it ('task n/a' if none do)."""
    values = [h[key][task] for h in heads if h[key].get(task) is not None]
    if not values:
        return f"{task} n/a"
    spread = f" +- {statistics.stdev(values):.1f}" if len(values) > 1 else ""
    return f"{task} {statistics.mean(values):.1f}{spread}"


def sweep_markdown(summary: dict) -> str:
    lines = [
        "# Sweep",
        "",
        "| setting | runs | final return per task (mean over seeds) | forgetting per task | flipped share |",
        "|---|---|---|---|---|",
    ]
    for name, s in summary["settings"].items():
        heads = s["runs_summary"]
        tasks = sorted({t for h in heads for t in h["final_return_per_task"]})
        returns = ", ".join(_across_seeds(heads, "final_return_per_task", t) for t in tasks) or "n/a"
        forgetting = ", ".join(_across_seeds(heads, "forgetting_per_task", t) for t in tasks) or "n/a"
        flips = [h["flipped_share"] for h in heads if h["flipped_share"] is not None]
        flipped = f"{statistics.mean(flips):.3f}" if flips else "n/a"
        lines.append(f"| {name} | {s['runs']} | {returns} | {forgetting} | {flipped} |")
    lines += [
        "",
        "Final return: the mean over the last W episodes of each task's last block. Forgetting: see "
        "the per-setting summary.md (Continual World's F_i, for alternating tasks). +- is the sample "
        "standard deviation over seeds.",
        "",
    ]
    return "\n".join(lines)
