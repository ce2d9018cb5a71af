"""The published results: sweep folders in, `results.json`, curves (PNG) and a README out.

An experiment is a `dpa sweep` folder: OUT/<setting>/seed-<seed>/ run folders, each with
its config.json, run.json, metrics.jsonl and eval.jsonl, or an archive of such runs
(`run_archive`: training.json instead of metrics.jsonl). Only finished runs count. Per run,
the continual-learning metrics of `continual_metrics` come from its evaluations, with the
task blocks its config puts them in; per setting, their means and 95 % bootstrap CIs over
seeds; per setting, its difference to the experiment's baseline (plain PPO, lambda 0, unless
the experiment names another setting, or another experiment's) with the 95 % CI of Welch's t
for the difference of the two means (see `difference` for why not the bootstrap). A
difference whose CI holds 0 is reported as "no difference". Runs that followed a detector's
task labels are also scored on those labels (`detection_scoring.score_labels`).

Everything a README says with a number is read from the dict `experiment_results` returns,
which is also what results.json holds.
"""

from __future__ import annotations

import dataclasses
import json
import math
import warnings
from collections import Counter
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dpa_analysis.answers import Answers, answers, count, plural
from dpa_analysis.continual_metrics import (
    CI_LEVEL,
    CI_RESAMPLES,
    Curve,
    Estimate,
    RunEvaluation,
    across_runs,
    estimate,
    evaluate_run,
)
from dpa_analysis.detection_scoring import LabelScore, score_labels
from dpa_analysis.run_archive import ArchiveError, read_training, run_status
from dpa_msgs_py import contract
from dpa_msgs_py.record_log import read_evaluations, read_rechecks, read_task_changes
from dpa_msgs_py.records import Recheck, task_label

BASELINE = "lam-0"
# A setting `ref-<task>` holds single-task reference runs of that task (one block, from
# scratch): not a row of the tables, but what the other settings' forward transfer is against.
REFERENCE_PREFIX = "ref-"
# Per-task metrics in the tables: (key in RunEvaluation, column title, higher is better).
TABLE_METRICS = (
    ("forgetting_per_task", "forgetting", False),
    ("worst_retention_per_task", "worst-case retention", True),
    ("final", "final return", True),
    ("forward_transfer", "forward transfer", True),
    ("flipped_share_while_trained", "evaluated flip share while trained", False),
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
    warm_starts: int  # rollouts dropped for flipping, the policy restored (the warm start)
    final_flip_share: float | None  # the last evaluation's share of episodes that flipped (all tasks)
    wall_s: float
    commit: str
    machines: list[str]  # run.json's: empty for runs from before it recorded them
    config: dict  # config.json: the run's flat sim and learner configs
    labels: LabelScore | None  # a run that followed a detector: its labels against the schedule
    rechecks: list[Recheck]  # `dpa recheck`'s reruns of its first env-steps, oldest first


def blocks_of(config: dict) -> list[tuple[str, int]]:
    """(task, start env-step) of every block the sim's schedule made in the run."""
    sim, learner = config[contract.SIM_NODE.name], config[contract.LEARNER_NODE.name]
    tasks, every, total = sim["tasks"], sim["switch_every"], learner["total_env_steps"]
    first = tasks.index(sim["initial_task"])
    if not every:
        return [(tasks[first], 0)]
    return [(tasks[(first + k) % len(tasks)], k * every) for k in range(math.ceil(total / every))]


def read_run_folder(path: Path, setting: str, references: dict[str, Curve] | None = None) -> RunFolder | None:
    """A finished run's folder, evaluated (forward transfer against `references`, per task);
    None when it has not finished (or is not a run). ArchiveError, or RecordLogError, for a
    finished run with a file that cannot be read."""
    status = run_status(path)
    if status is None or not status.finished:
        return None
    try:
        config = json.loads((path / contract.CONFIG_FILE).read_text())
    except (OSError, ValueError) as err:
        raise ArchiveError(f"{path / contract.CONFIG_FILE}: not the run's configuration ({err})") from err
    seed = int(path.name.removeprefix("seed-"))
    evaluations = read_evaluations(path / contract.EVAL_FILE)
    blocks = blocks_of(config)
    evaluation = evaluate_run(path.name, evaluations, blocks, references)
    final = max((e.env_steps for e in evaluations), default=None)
    last = [e for e in evaluations if e.deterministic and e.env_steps == final]
    training = read_training(path)
    labels = None
    if config[contract.LEARNER_NODE.name].get("task_source") == "detector":
        changes = read_task_changes(path / contract.TASK_CHANGES_FILE)
        labels = score_labels(changes, blocks, task_label(0))
    return RunFolder(
        setting,
        seed,
        path,
        evaluation,
        training.train_flip_share,
        training.warm_starts,
        float(np.mean([e.flipped_share for e in last])) if last else None,
        status.wall_s,
        status.commit,
        status.machines,
        config,
        labels,
        read_rechecks(path / contract.RECHECKS_FILE),
    )


def _rechecks(runs: Sequence[RunFolder]) -> dict[str, dict[str, list[str]]]:
    """Per machine that reran cells (`dpa recheck`), the cells whose first evaluations came out
    the same and those that did not, by each cell's last recheck there."""
    last: dict[tuple[str, str], Recheck] = {}
    for run in runs:
        for check in run.rechecks:
            if check.compared:  # a rerun stopped before the first evaluation checked nothing
                last[("; ".join(check.machines), f"{run.setting}/seed-{run.seed}")] = check
    out: dict[str, dict[str, list[str]]] = {}
    for (machine, cell), check in sorted(last.items()):
        out.setdefault(machine, {"same": [], "different": []})["same" if check.same else "different"].append(
            cell
        )
    return out


def _read_setting(setting_dir: Path, references: dict[str, Curve] | None = None) -> list[RunFolder]:
    runs = [
        read_run_folder(p, setting_dir.name, references) for p in setting_dir.glob("seed-*") if p.is_dir()
    ]
    return sorted((r for r in runs if r is not None), key=lambda r: r.seed)


def reference_curve(runs: Sequence[RunFolder], task: str) -> Curve:
    """The mean over reference runs of their evaluated curve of `task`, at the env-steps all have."""
    curves = [dict(r.evaluation.curves.get(task, [])) for r in runs]
    common = sorted(set.intersection(*(set(c) for c in curves))) if curves else []
    return [(t, float(np.mean([c[t] for c in curves]))) for t in common]


def read_experiment(
    folder: Path, first: str = BASELINE
) -> tuple[dict[str, list[RunFolder]], dict[str, list[RunFolder]]]:
    """Every setting's finished runs, by seed: setting `first` first, then the others by name;
    and apart, the reference settings' (`ref-<task>`), whose curves the others' forward
    transfer is computed against. NotAnExperiment when there are no runs but references."""
    dirs = sorted((p for p in folder.iterdir() if p.is_dir()), key=lambda p: (p.name != first, p.name))
    is_reference = {d.name: d.name.startswith(REFERENCE_PREFIX) for d in dirs}
    references = {d.name: runs for d in dirs if is_reference[d.name] and (runs := _read_setting(d))}
    curves = {}  # task -> its references' mean curve
    for name, runs in references.items():
        task = name.removeprefix(REFERENCE_PREFIX)
        if curve := reference_curve(runs, task):
            curves[task] = curve
    settings = {d.name: runs for d in dirs if not is_reference[d.name] and (runs := _read_setting(d, curves))}
    if not settings:
        raise NotAnExperiment(f"{folder} holds no finished run (OUT/<setting>/seed-<n>/run.json)")
    return settings, references


def difference(baseline: Sequence[float], other: Sequence[float], share: bool = False) -> Estimate | None:
    """mean(other) - mean(baseline) with the 95 % CI of Welch's t (variances not assumed equal);
    of two `share`s (values in [0, 1]) the CI is cut to [-1, 1], where their difference lies.

    Not a bootstrap: with this project's 3-5 seeds a side, a percentile bootstrap interval of
    the difference excluded 0 in 13-24 % of comparisons of two normal samples of one
    distribution, Welch's in 3-6 % (`scripts/verdict_null_rate.py`): the bootstrap's verdicts
    claimed effects that are not there three to five times as often as 95 % allows."""
    from scipy.stats import ttest_ind

    a, b = np.asarray(baseline, dtype=float), np.asarray(other, dtype=float)
    if a.size == 0 or b.size == 0:
        return None
    result = Estimate(min(a.size, b.size), float(b.mean() - a.mean()))
    if a.size > 1 and b.size > 1:
        if a.var() == 0 and b.var() == 0:  # no spread on either side: the difference is exact
            result.ci_low = result.ci_high = result.mean
        else:
            with warnings.catch_warnings():  # one side's equal values (B's flip shares of 0.909):
                # scipy doubts a variance of 0, which is exact here and what Welch's t then uses
                warnings.filterwarnings("ignore", "Precision loss", RuntimeWarning)
                ci = ttest_ind(b, a, equal_var=False).confidence_interval(CI_LEVEL)
            result.ci_low, result.ci_high = float(ci.low), float(ci.high)
            if share:  # Welch's interval assumes no bounds (D's ran to +-1.3)
                result.ci_low, result.ci_high = max(result.ci_low, -1.0), min(result.ci_high, 1.0)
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


def experiment_results(folder: Path, first: str = BASELINE) -> dict:
    """The experiment's results as plain data, setting `first` first: what results.json holds
    for it, before `compare_settings` adds the comparisons."""
    settings, references = read_experiment(folder, first)
    first_run = next(iter(settings.values()))[0]
    every_run = [r for runs in (*settings.values(), *references.values()) for r in runs]
    sim, learner = first_run.config[contract.SIM_NODE.name], first_run.config[contract.LEARNER_NODE.name]
    out: dict = {
        "folder": str(folder),
        "protocol": {
            "tasks": sim["tasks"],
            "initial_task": sim["initial_task"],
            "switch_every": sim["switch_every"],
            "total_env_steps": learner["total_env_steps"],
            "num_envs": sim["num_envs"],
            "eval_every": learner["eval_every"],
            "blocks": len(blocks_of(first_run.config)),
        },
        "commits": sorted({r.commit for r in every_run}),
        # a seed repeats its numbers only on the same kind of machine (run_status.machines)
        "machines": {
            m: sum(m in r.machines for r in every_run)
            for m in sorted({m for r in every_run for m in r.machines})
        },
        "runs_without_machine": sum(not r.machines for r in every_run),
        "rechecks": _rechecks(every_run),
        # runs by float kernels: portable ones repeat on any x86-64 CPU (dpa_runtime.float_kernels)
        "float_kernels": dict(
            Counter(
                r.config[contract.LEARNER_NODE.name].get("float_kernels", contract.FLOAT_KERNELS_NATIVE)
                for r in every_run
            )
        ),
        "wall_hours": sum(r.wall_s for r in every_run) / 3600,
        "references": {name: [r.seed for r in runs] for name, runs in references.items()},
        "settings": {},
    }
    for name, runs in settings.items():
        together = across_runs([r.evaluation for r in runs])
        entry: dict = {
            "seeds": [r.seed for r in runs],
            "anchor": {
                k.removeprefix("anchor."): v
                for k, v in runs[0].config[contract.LEARNER_NODE.name].items()
                if k in ("anchor.lam", "anchor.schedule", "anchor.kl_target", "anchor.kl_step")
            },
            "average_performance": _estimate_json(together.average_performance),
            "train_flip_share": _estimate_json(estimate([r.train_flip_share for r in runs])),
            "warm_starts": [r.warm_starts for r in runs],  # per run, in the order of the seeds
            "final_flip_share": _estimate_json(estimate([r.final_flip_share for r in runs])),
            "metrics": {
                key: {
                    task: {"estimate": _estimate_json(est)}
                    for task, est in together.per_task.get(key, {}).items()
                }
                for key, _, _ in TABLE_METRICS
            },
            "curves": {
                task: [
                    {"env_steps": t, "mean": e.mean, "ci_low": e.ci_low, "ci_high": e.ci_high}
                    for t, e in points
                ]
                for task, points in together.curves.items()
            },
        }
        scores = [(r.seed, r.labels) for r in runs if r.labels is not None]
        if scores:
            entry["labels"] = _labels_json(scores)
        out["settings"][name] = entry
    return out


def _labels_json(scores: list[tuple[int, LabelScore]]) -> dict:
    """The label scores of a setting's runs, summed, and each run's."""
    total = {
        key: sum(getattr(s, key) for _, s in scores)
        for key in (
            "switches",
            "false_alarms",
            "returns",
            "returns_relabelled",
            "new_bodies",
            "new_bodies_new_label",
        )
    }
    delays = [d for _, s in scores for d in s.delays]
    total["detected"] = len(delays)
    total["delay_median"] = float(np.median(delays)) if delays else None
    total["delay_max"] = max(delays, default=None)
    total["per_run"] = [{"seed": seed, **dataclasses.asdict(s)} for seed, s in scores]
    return total


# The figures that are shares of episodes or env-steps, in [0, 1].
SHARES = ("train_flip_share", "final_flip_share", "flipped_share_while_trained")
# Whole-setting figures compared with the baseline too: (key in a setting's entry, title, higher is better)
SETTING_METRICS = (
    ("average_performance", "average performance", True),
    ("train_flip_share", "training flip share", False),
    ("final_flip_share", "evaluated flip share", False),
)


def compare_settings(result: dict, baseline: str, base: dict | None) -> None:
    """Each setting of `result` but the baseline itself against the baseline's entry `base`
    (of this experiment or another), metric by metric: the difference of the means with its
    95 % CI, and its verdict. `base` None: nothing to compare with (its runs have not finished)."""
    result["baseline"] = baseline
    if base is None:
        return
    result["baseline_seeds"] = base["seeds"]
    for entry in result["settings"].values():
        if entry is base:
            continue
        for key, _, higher in TABLE_METRICS:
            for task, item in entry["metrics"][key].items():
                theirs = base["metrics"].get(key, {}).get(task)
                if theirs is not None:
                    diff = difference(theirs["estimate"]["values"], item["estimate"]["values"], key in SHARES)
                    item["vs_baseline"], item["verdict"] = _estimate_json(diff), verdict(diff, higher)
        for key, _, higher in SETTING_METRICS:
            if entry[key] is not None and base[key] is not None:
                diff = difference(base[key]["values"], entry[key]["values"], key in SHARES)
                entry[f"{key}_vs_baseline"], entry[f"{key}_verdict"] = (
                    _estimate_json(diff),
                    verdict(diff, higher),
                )


# --- writing the report -----------------------------------------------------------------------


@dataclass
class ExperimentSpec:
    name: str  # e.g. "A": the README's section, the figure's file name
    folder: Path  # the sweep's OUT
    config: str = ""  # the experiment file the sweep ran (for the protocol and the commands)
    baseline: str = BASELINE  # a setting of this experiment, or "EXPERIMENT/SETTING" of another
    planned: dict[str, list[int]] | None = None  # the experiment file's grid: setting -> seeds
    choose: bool = True  # whether the answers take a setting (False: a control experiment)


def not_run(planned: dict[str, list[int]], result: dict) -> dict[str, list[int]]:
    """The (setting, seed) cells of the planned grid that have no finished run here."""
    finished = {name: s["seeds"] for name, s in result["settings"].items()} | result["references"]
    missing = {name: [n for n in seeds if n not in finished.get(name, [])] for name, seeds in planned.items()}
    return {name: seeds for name, seeds in missing.items() if seeds}


def resolve_baseline(spec: ExperimentSpec, results: dict[str, dict]) -> tuple[dict | None, str]:
    """The baseline's entry (None when it has no finished run) and, when there is none, why."""
    experiment, _, setting = spec.baseline.rpartition("/")
    experiment = experiment or spec.name
    if experiment not in results:
        return (
            None,
            f"its baseline {spec.baseline} is in experiment {experiment}, which this report leaves out",
        )
    entry = results[experiment]["settings"].get(setting)
    return entry, "" if entry is not None else f"the baseline {spec.baseline} has no finished run"


def _machines_line(result: dict) -> str:
    """Where the runs ran: with native float kernels the same seed gives the same numbers only
    on the same kind of CPU; portable ones do not depend on the x86-64 CPU."""
    ran = [f"{m} ({count(n, 'run')})" for m, n in result["machines"].items()]
    if result["runs_without_machine"]:
        ran.append(f"not recorded for {count(result['runs_without_machine'], 'run')} (older code)")
    portable = result["float_kernels"].get(contract.FLOAT_KERNELS_PORTABLE, 0)
    native = result["float_kernels"].get(contract.FLOAT_KERNELS_NATIVE, 0)
    line = f"* Machines: {'; '.join(ran)}."
    if portable:
        line += (
            f" {'Every run' if not native else count(portable, 'run')} ran `float_kernels: portable`, "
            "whose numbers do not depend on the x86-64 CPU (checked on one kind of CPU only)."
        )
    if native:
        line += (
            " A cell of native float kernels repeats its numbers on a machine of its own kind; "
            "another CPU's kernels make another run of the same seed."
        )
    for machine, cells in result["rechecks"].items():
        checked = len(cells["same"]) + len(cells["different"])
        line += (
            f" Rerun by `dpa recheck` on {machine}: {len(cells['same'])} of {checked} cells gave their "
            "archived evaluations"
            + (f" (not {', '.join(cells['different'])})" if cells["different"] else "")
            + "."
        )
    return line


def _fmt(e: dict | None, digits: int = 0) -> str:
    if e is None:
        return "n/a"
    spec = f".{digits}f"
    if e["ci_low"] is None:
        return f"{e['mean']:{spec}} (n={e['runs']})"
    return f"{e['mean']:{spec}} [{e['ci_low']:{spec}}, {e['ci_high']:{spec}}]"


def _digits(key: str) -> int:
    if key in SHARES:
        return 3
    return 2 if key in ("worst_retention_per_task", "forward_transfer") else 0


def _protocol_line(p: dict) -> str:
    if p["switch_every"]:
        schedule = f"tasks {' <-> '.join(p['tasks'])}, a switch every {p['switch_every']:,} env-steps"
        evaluated = "every task evaluated every {:,} env-steps and at every switch"
    else:
        schedule = f"task {p['initial_task']} only (no switch)"
        evaluated = "evaluated every {:,} env-steps"
    return (
        f"* Protocol: {schedule}, {p['total_env_steps']:,} env-steps per run "
        f"({count(p['blocks'], 'block')}), "
        f"{p['num_envs']} envs, {evaluated.format(p['eval_every'])} (deterministic policy, unshaped return)."
    )


def experiment_markdown(
    spec: ExperimentSpec, result: dict, figure: str, found: Answers | None, no_baseline: str = ""
) -> list[str]:
    settings = result["settings"]
    tasks = result["protocol"]["tasks"]
    runs = ", ".join(f"{n} {plural(len(s['seeds']), 'seed')} {s['seeds']}" for n, s in settings.items())
    lines = [
        f"## Experiment {spec.name}",
        "",
        _protocol_line(result["protocol"]),
        f"* Runs: {runs}; {result['wall_hours']:.1f} h of one core in all; "
        f"code {', '.join(result['commits'])}.",
        _machines_line(result),
        f"* Experiment file: `{spec.config or 'not given'}`; the sweep: "
        f"`dpa sweep --config {spec.config or 'FILE'} --out OUT` (run again, it goes on where it "
        f"stopped), then `dpa archive OUT {result['folder']}` (its finished runs to those read here).",
        f"* One cell again: `dpa train --config {result['folder']}/<setting>/seed-<n>.yaml "
        f"--out OUT/<setting>/seed-<n>` (the file the sweep wrote for that run), then "
        f"`dpa archive OUT {result['folder']}` says whether its numbers are the archived ones; "
        f"`dpa recheck {result['folder']} <setting>/seed-<n>` reruns its first "
        f"{contract.RECHECK_STEPS:,} env-steps (a minute) and compares those evaluations.",
        *_reference_lines(result),
        *_not_run_lines(result),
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
    header += [title for _, title, _ in SETTING_METRICS]
    lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for name, s in settings.items():
        row = [name, str(len(s["seeds"]))]
        for key, _, t in columns:
            item = s["metrics"][key].get(t)
            row.append(_fmt(item["estimate"] if item else None, _digits(key)))
        row += [_fmt(s[key], _digits(key)) for key, _, _ in SETTING_METRICS]
        lines.append("| " + " | ".join(row) + " |")
    warm = {name: s["warm_starts"] for name, s in settings.items() if any(s["warm_starts"])}
    if warm:
        runs = "; ".join(f"{name} {counts}" for name, counts in warm.items())
        lines += ["", f"Rollouts dropped by the warm start (per run, in the order of the seeds): {runs}."]
    lines += ["", *label_lines(result), *conclusion_lines(result, no_baseline)]
    if found:
        lines += ["", *found.lines()]
    return lines


def _reference_lines(result: dict) -> list[str]:
    if not result["protocol"]["switch_every"]:
        return ["* Forward transfer: one task, no switch, so nothing to transfer to."]
    if not result["references"]:
        return ["* Forward transfer: no single-task reference runs (`ref-<task>` settings), so not computed."]
    refs = ", ".join(f"{name} seeds {seeds}" for name, seeds in result["references"].items())
    return [
        f"* Forward transfer of a task over its first block, against the mean curve of its "
        f"single-task reference runs: {refs}."
    ]


def _not_run_lines(result: dict) -> list[str]:
    missing = result.get("not_run")
    if missing is None:  # no experiment file given: no grid to hold the runs against
        return []
    if not missing:
        return ["* Every run of the experiment file's grid (settings x seeds) is here."]
    cells = "; ".join(f"{name} {plural(len(seeds), 'seed')} {seeds}" for name, seeds in missing.items())
    return [f"* Not run, of the experiment file's grid (or not finished): {cells}."]


def label_lines(result: dict) -> list[str]:
    """For the settings whose runs followed a detector: how its task labels fared."""
    lines = []
    for name, s in result["settings"].items():
        if "labels" not in s:
            continue
        t = s["labels"]
        delay = (
            ""
            if t["delay_median"] is None
            else f" (delay median {t['delay_median']:,.0f} env-steps, max {t['delay_max']:,})"
        )
        returned = f"{t['returns_relabelled']} of {t['returns']}"
        share = f" ({t['returns_relabelled'] / t['returns']:.0%})" if t["returns"] else ""
        runs, alarms = count(len(t["per_run"]), "run"), count(t["false_alarms"], "false alarm")
        lines.append(
            f"* **{name}** followed the detector's labels ({runs}): {t['detected']} of "
            f"{t['switches']} switches detected{delay}, {alarms}; {returned} returns "
            f"to a known body given that body's label back{share}; {t['new_bodies_new_label']} of "
            f"{t['new_bodies']} new bodies given a new label."
        )
    return lines + [""] if lines else []


def conclusion_lines(result: dict, no_baseline: str = "") -> list[str]:
    """Each setting against the baseline, metric by metric: the difference of the means with
    its 95 % CI, and the verdict it supports."""
    settings, baseline = result["settings"], result["baseline"]
    if no_baseline:
        return [f"Nothing compared: {no_baseline}."]
    others = {name: s for name, s in settings.items() if name != baseline}
    if not others:
        return [f"Only the baseline ({baseline}) has finished runs: no comparison yet."]
    lines = [f"Against the baseline {baseline}, difference of the means [95 % CI, Welch's t]:", ""]
    for name, s in others.items():
        parts = []
        for key, title, _ in TABLE_METRICS:
            for task, item in s["metrics"].get(key, {}).items():
                if item.get("vs_baseline") is not None:
                    parts.append(
                        f"{title} {task} {_fmt(item['vs_baseline'], _digits(key))}: {item['verdict']}"
                    )
        for key, title, _ in SETTING_METRICS:
            if s.get(f"{key}_vs_baseline") is not None:
                parts.append(f"{title} {_fmt(s[f'{key}_vs_baseline'], _digits(key))}: {s[f'{key}_verdict']}")
        lines.append(f"* **{name}** ({count(len(s['seeds']), 'seed')}): " + "; ".join(parts) + ".")
    return lines


def summary_lines(name: str, result: dict, found: Answers) -> list[str]:
    """One experiment in the report's "In short": its tasks, the choice, the answers shown."""
    tasks = result["protocol"]["tasks"]
    pair = " <-> ".join(tasks) if result["protocol"]["switch_every"] else f"{tasks[0]} alone"
    head, *shown = found.summary()
    return [f"* **{name}** ({pair}), {head}", *(f"  {line}" for line in shown)]


def write_results(experiments: Sequence[ExperimentSpec], out: Path, command: str, notes: str = "") -> Path:
    """results.json, <name>_curves.png per experiment and README.md in `out`; the README's path.
    Every experiment is read before any is compared: a baseline may be another experiment's."""
    from dpa_analysis.plots import plot_settings

    out.mkdir(parents=True, exist_ok=True)
    results = {
        spec.name: experiment_results(spec.folder, spec.baseline.rpartition("/")[2]) for spec in experiments
    }
    doc: dict = {
        "generated_by": command,
        "ci": f"{CI_LEVEL:.0%} bootstrap over seeds, {CI_RESAMPLES} resamples",
        "ci_of_differences": f"{CI_LEVEL:.0%} Welch's t",
        "experiments": results,
    }
    sections, summary = [], []
    for spec in experiments:
        result = results[spec.name]
        if spec.planned is not None:
            result["not_run"] = not_run(spec.planned, result)
        base, no_baseline = resolve_baseline(spec, results)
        compare_settings(result, spec.baseline, base)
        found = answers(result, result.get("baseline_seeds"), spec.choose)
        figure = f"{spec.name}_curves.png"
        plot_settings(result, f"Experiment {spec.name}", out / figure)
        sections += experiment_markdown(spec, result, figure, found, no_baseline) + [""]
        if found:
            summary += summary_lines(spec.name, result, found)
    lines = [
        "# Results: does anchoring keep what was learned?",
        "",
        f"Generated by `{command}` from the finished runs in those folders (sweeps or their "
        "archives); every number below is read from "
        "[results.json](results.json). Definitions of the metrics: `dpa_analysis.continual_metrics` "
        "(forgetting is positive when a task's return fell while another was trained, negative "
        "when it rose; retention is the return after / before; average performance the mean over "
        "tasks of the last evaluation; CIs are over seeds). The tables' intervals are 95 % "
        "percentile bootstrap intervals over seeds; with 3 and 5 seeds they held the true mean of "
        "simulated normal samples in only about 73 % and 83 % of cases, so read them as narrower "
        "than 95 %. Every difference from a baseline, and so every verdict and answer, uses "
        "Welch's t interval instead, which claimed an effect between samples of one "
        "distribution in 3-6 % of cases where the bootstrap did in 13-24 % "
        "(`scripts/verdict_null_rate.py`).",
        "",
    ]
    if summary:
        lines += [
            "## In short",
            "",
            "Each experiment's choice by the rules of `dpa_analysis.answers`, with the chosen "
            "setting's whole answer (mean difference from the baseline [95 % CI, Welch's t]); its section "
            "below has the evidence, and the seeds not run yet.",
            "",
            *summary,
            "",
        ]
    lines += sections
    if notes:
        lines += [notes.rstrip(), ""]
    (out / "results.json").write_text(json.dumps(doc, indent=1) + "\n")
    readme = out / "README.md"
    readme.write_text("\n".join(lines))
    return readme
