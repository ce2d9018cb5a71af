"""The published results: sweep folders in, `results.json`, curves (PNG) and a README out.

An experiment is a `dpa sweep` folder: OUT/<setting>/seed-<seed>/ run folders, each with
its config.json, run.json, metrics.jsonl and eval.jsonl. Only finished runs count. Per run,
the continual-learning metrics of `continual_metrics` come from its evaluations, with the
task blocks its config puts them in; per setting, their means and 95 % bootstrap CIs over
seeds; per anchored setting, its difference to the baseline (plain PPO, lambda 0) with a 95 %
bootstrap CI of the difference of the two means (seeds resampled within each setting). A
difference whose CI holds 0 is reported as "no difference".

Everything a README says with a number is read from the dict `experiment_results` returns,
which is also what results.json holds.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dpa_analysis.continual_metrics import (
    CI_LEVEL,
    CI_RESAMPLES,
    CI_SEED,
    Estimate,
    RunEvaluation,
    across_runs,
    estimate,
    evaluate_run,
)
from dpa_msgs_py import contract
from dpa_msgs_py.record_log import read_evaluations, read_metrics

BASELINE = "lam-0"
# Per-task metrics in the tables: (key in RunEvaluation, column title, higher is better).
TABLE_METRICS = (
    ("forgetting_per_task", "forgetting", False),
    ("worst_retention_per_task", "worst-case retention", True),
    ("final", "final return", True),
    ("forward_transfer", "forward transfer", True),
)


class NotAnExperiment(ValueError):
    """A folder that holds no finished run of a sweep; the message says what it lacks."""


@dataclass
class RunFolder:
    setting: str
    seed: int
    path: Path
    evaluation: RunEvaluation
    train_flip_share: float | None  # the share of training env-steps with head or torso down
    wall_s: float
    commit: str
    config: dict  # config.json: the run's flat sim and learner configs


def blocks_of(config: dict) -> list[tuple[str, int]]:
    """(task, start env-step) of every block the sim's schedule made in the run."""
    sim, learner = config[contract.SIM_NODE.name], config[contract.LEARNER_NODE.name]
    tasks, every, total = sim["tasks"], sim["switch_every"], learner["total_env_steps"]
    first = tasks.index(sim["initial_task"])
    if not every:
        return [(tasks[first], 0)]
    return [(tasks[(first + k) % len(tasks)], k * every) for k in range(math.ceil(total / every))]


def read_run_folder(path: Path, setting: str) -> RunFolder | None:
    """A finished run's folder, evaluated; None when it has not finished (or is not a run)."""
    try:
        status = json.loads((path / contract.RUN_FILE).read_text())
        config = json.loads((path / "config.json").read_text())
    except (OSError, ValueError):
        return None
    if status.get("state") != "finished":
        return None
    seed = int(path.name.removeprefix("seed-"))
    evaluation = evaluate_run(path.name, read_evaluations(path / contract.EVAL_FILE), blocks_of(config))
    rates = [row.flip_rate for row in read_metrics(path / contract.METRICS_FILE)]
    return RunFolder(
        setting,
        seed,
        path,
        evaluation,
        float(np.mean(rates)) if rates else None,
        float(status.get("wall_s", 0.0)),
        status.get("commit", ""),
        config,
    )


def read_experiment(folder: Path) -> dict[str, list[RunFolder]]:
    """Every setting's finished runs, by seed. NotAnExperiment when there are none."""
    settings: dict[str, list[RunFolder]] = {}
    # plain PPO first, then the others by name
    for setting_dir in sorted(
        (p for p in folder.iterdir() if p.is_dir()), key=lambda p: (p.name != BASELINE, p.name)
    ):
        runs = [read_run_folder(p, setting_dir.name) for p in setting_dir.glob("seed-*") if p.is_dir()]
        runs = sorted((r for r in runs if r is not None), key=lambda r: r.seed)
        if runs:
            settings[setting_dir.name] = runs
    if not settings:
        raise NotAnExperiment(f"{folder} holds no finished run (OUT/<setting>/seed-<n>/run.json)")
    return settings


def difference(baseline: Sequence[float], other: Sequence[float]) -> Estimate | None:
    """mean(other) - mean(baseline) with a 95 % bootstrap CI (each group resampled on its own)."""
    a, b = np.asarray(baseline, dtype=float), np.asarray(other, dtype=float)
    if a.size == 0 or b.size == 0:
        return None
    result = Estimate(min(a.size, b.size), float(b.mean() - a.mean()))
    if a.size > 1 and b.size > 1:
        rng = np.random.default_rng(CI_SEED)
        draws = rng.choice(b, (CI_RESAMPLES, b.size)).mean(1) - rng.choice(a, (CI_RESAMPLES, a.size)).mean(1)
        tail = (1 - CI_LEVEL) / 2 * 100
        result.ci_low, result.ci_high = (float(x) for x in np.percentile(draws, [tail, 100 - tail]))
    return result


def verdict(diff: Estimate | None, higher_is_better: bool) -> str:
    """'better' / 'worse' when the CI of the difference excludes 0, else 'no difference'."""
    if diff is None or diff.ci_low is None:
        return "too few seeds"
    if diff.ci_low <= 0 <= diff.ci_high:
        return "no difference"
    return "better" if (diff.mean > 0) == higher_is_better else "worse"


def _estimate_json(e: Estimate | None) -> dict | None:
    if e is None:
        return None
    return {"mean": e.mean, "ci_low": e.ci_low, "ci_high": e.ci_high, "runs": e.runs, "values": e.values}


def experiment_results(folder: Path, baseline: str = BASELINE) -> dict:
    """The experiment's results as plain data: what results.json holds for it."""
    settings = read_experiment(folder)
    first = next(iter(settings.values()))[0]
    sim, learner = first.config[contract.SIM_NODE.name], first.config[contract.LEARNER_NODE.name]
    out: dict = {
        "folder": str(folder),
        "protocol": {
            "tasks": sim["tasks"],
            "initial_task": sim["initial_task"],
            "switch_every": sim["switch_every"],
            "total_env_steps": learner["total_env_steps"],
            "num_envs": sim["num_envs"],
            "eval_every": learner["eval_every"],
            "blocks": len(blocks_of(first.config)),
        },
        "commits": sorted({r.commit for runs in settings.values() for r in runs}),
        "wall_hours": sum(r.wall_s for runs in settings.values() for r in runs) / 3600,
        "settings": {},
    }
    base_runs = settings.get(baseline, [])
    for name, runs in settings.items():
        evaluations = [r.evaluation for r in runs]
        together = across_runs(evaluations)
        entry: dict = {
            "seeds": [r.seed for r in runs],
            "anchor": {
                k.removeprefix("anchor."): v
                for k, v in runs[0].config[contract.LEARNER_NODE.name].items()
                if k in ("anchor.lam", "anchor.schedule", "anchor.kl_target", "anchor.kl_step")
            },
            "average_performance": _estimate_json(together.average_performance),
            "train_flip_share": _estimate_json(estimate([r.train_flip_share for r in runs])),
            "metrics": {},
            "curves": {
                task: [
                    {"env_steps": t, "mean": e.mean, "ci_low": e.ci_low, "ci_high": e.ci_high}
                    for t, e in points
                ]
                for task, points in together.curves.items()
            },
        }
        for key, _, higher in TABLE_METRICS:
            for task, est in together.per_task.get(key, {}).items():
                item = {"estimate": _estimate_json(est)}
                if name != baseline and base_runs:
                    base = [v for r in base_runs if (v := getattr(r.evaluation, key).get(task)) is not None]
                    diff = difference(base, est.values)
                    item["vs_baseline"] = _estimate_json(diff)
                    item["verdict"] = verdict(diff, higher)
                entry["metrics"].setdefault(key, {})[task] = item
        if name != baseline and base_runs:
            base_avg = [
                r.evaluation.average_performance
                for r in base_runs
                if r.evaluation.average_performance is not None
            ]
            mine = [
                r.evaluation.average_performance for r in runs if r.evaluation.average_performance is not None
            ]
            diff = difference(base_avg, mine)
            entry["average_performance_vs_baseline"] = _estimate_json(diff)
            entry["average_performance_verdict"] = verdict(diff, True)
        out["settings"][name] = entry
    return out


# --- writing the report -----------------------------------------------------------------------


@dataclass
class ExperimentSpec:
    name: str  # e.g. "A": the README's section, the figure's file name
    folder: Path  # the sweep's OUT
    config: str = ""  # the experiment file the sweep ran (for the protocol and the commands)


def _fmt(e: dict | None, digits: int = 0) -> str:
    if e is None:
        return "n/a"
    spec = f".{digits}f"
    if e["ci_low"] is None:
        return f"{e['mean']:{spec}} (n={e['runs']})"
    return f"{e['mean']:{spec}} [{e['ci_low']:{spec}}, {e['ci_high']:{spec}}]"


def _digits(key: str) -> int:
    return 2 if key in ("worst_retention_per_task", "forward_transfer") else 0


def experiment_markdown(spec: ExperimentSpec, result: dict, figure: str) -> list[str]:
    p = result["protocol"]
    settings = result["settings"]
    tasks = p["tasks"]
    runs = ", ".join(f"{n} seeds {s['seeds']}" for n, s in settings.items())
    lines = [
        f"## Experiment {spec.name}",
        "",
        f"* Protocol: tasks {' <-> '.join(tasks)}, a switch every {p['switch_every']:,} env-steps, "
        f"{p['total_env_steps']:,} env-steps per run ({p['blocks']} blocks), {p['num_envs']} envs, "
        f"every task evaluated every {p['eval_every']:,} env-steps and at every switch "
        "(deterministic policy, unshaped return).",
        f"* Runs: {runs}; {result['wall_hours']:.1f} h of one core in all; "
        f"code {', '.join(result['commits'])}.",
        f"* Experiment file: `{spec.config or 'not given'}`; the sweep: "
        f"`dpa sweep --config {spec.config or 'FILE'} --out {result['folder']}` "
        "(run again, it goes on where it stopped).",
        f"* One cell again: `dpa train --config {result['folder']}/<setting>/seed-<n>.yaml --out DIR`, "
        "the file the sweep wrote for that run (the same seed gives the same numbers).",
        "",
        f"![evaluated returns]({figure})",
        "",
        "Mean over seeds [95 % bootstrap CI]:",
        "",
    ]
    # A column no setting has a value for (forward transfer without reference runs) is left out.
    columns = [
        (key, title, t)
        for key, title, _ in TABLE_METRICS
        for t in tasks
        if any(t in s["metrics"].get(key, {}) for s in settings.values())
    ]
    header = ["setting", "seeds", *(f"{title} {t}" for _, title, t in columns)]
    header += ["average performance", "training flip share"]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for name, s in settings.items():
        row = [name, str(len(s["seeds"]))]
        for key, _, t in columns:
            item = s["metrics"][key].get(t)
            row.append(_fmt(item["estimate"] if item else None, _digits(key)))
        row += [_fmt(s["average_performance"]), _fmt(s["train_flip_share"], 3)]
        lines.append("| " + " | ".join(row) + " |")
    lines += ["", *conclusion_lines(result)]
    return lines


def conclusion_lines(result: dict) -> list[str]:
    """Each anchored setting against plain PPO, metric by metric: the difference of the means
    with its 95 % CI, and the verdict it supports."""
    settings = result["settings"]
    if BASELINE not in settings:
        return [f"No {BASELINE} (plain PPO) runs finished: nothing to compare against."]
    if len(settings) == 1:
        return [f"Only plain PPO ({BASELINE}) has finished runs: no comparison yet."]
    seeds = len(settings[BASELINE]["seeds"])
    lines = [f"Against plain PPO ({BASELINE}, {seeds} seeds), difference of the means [95 % CI]:", ""]
    for name, s in settings.items():
        if name == BASELINE:
            continue
        parts = []
        for key, title, _ in TABLE_METRICS:
            for task, item in s["metrics"].get(key, {}).items():
                if "vs_baseline" in item and item["vs_baseline"] is not None:
                    parts.append(
                        f"{title} {task} {_fmt(item['vs_baseline'], _digits(key))}: {item['verdict']}"
                    )
        if "average_performance_vs_baseline" in s:
            parts.append(
                f"average performance {_fmt(s['average_performance_vs_baseline'])}: "
                f"{s['average_performance_verdict']}"
            )
        lines.append(f"* **{name}** ({len(s['seeds'])} seeds): " + "; ".join(parts) + ".")
    return lines


def write_results(experiments: Sequence[ExperimentSpec], out: Path, command: str, notes: str = "") -> Path:
    """results.json, <name>_curves.png per experiment and README.md in `out`; the README's path."""
    from dpa_analysis.plots import plot_settings

    out.mkdir(parents=True, exist_ok=True)
    doc: dict = {
        "generated_by": command,
        "ci": f"{CI_LEVEL:.0%} bootstrap, {CI_RESAMPLES} resamples",
        "experiments": {},
    }
    lines = [
        "# Results: does anchoring keep what was learned?",
        "",
        f"Generated by `{command}` from the run folders; every number below is read from "
        "[results.json](results.json). Definitions of the metrics: `dpa_analysis.continual_metrics` "
        "(forgetting is positive when a task's return fell while another was trained, negative "
        "when it rose; retention is the return after / before; average performance the mean over "
        "tasks of the last evaluation; CIs are over seeds).",
        "",
    ]
    for spec in experiments:
        result = experiment_results(spec.folder)
        doc["experiments"][spec.name] = result
        figure = f"{spec.name}_curves.png"
        plot_settings(result, f"Experiment {spec.name}", out / figure)
        lines += experiment_markdown(spec, result, figure) + [""]
    if notes:
        lines += [notes.rstrip(), ""]
    (out / "results.json").write_text(json.dumps(doc, indent=1) + "\n")
    readme = out / "README.md"
    readme.write_text("\n".join(lines))
    return readme
