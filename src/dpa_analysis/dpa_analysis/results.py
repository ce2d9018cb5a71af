"""The published results: sweep folders in, `results.json`, curves (PNG) and a README out.

An experiment is a `dpa sweep` folder: OUT/<setting>/seed-<seed>/ run folders, each with
its config.json, run.json, metrics.jsonl and eval.jsonl, or an archive of such runs
(`run_archive`: training.json instead of metrics.jsonl). Only finished runs count. Per run,
the continual-learning metrics of `continual_metrics` come from its evaluations, with the
task blocks its config puts them in; per setting, their means and 95 % bootstrap CIs over
seeds; per setting, its difference to the experiment's baseline (plain PPO, lambda 0, unless
the experiment names another setting, or another experiment's) with the 95 % CI of Welch's t
for the difference of the two means (see `over_runs.difference` for why not the bootstrap). A
difference whose CI holds 0 is reported as "no difference". Runs that followed a detector's
task labels are also scored on those labels (`detection_scoring.score_labels`).

Everything a README says with a number is read from the `ExperimentResult` records that
`experiment_results` and `compare_settings` fill; results.json is written from the same records.
"""

from __future__ import annotations

import dataclasses
import json
from collections import Counter
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dpa_analysis.answers import Answers, answers
from dpa_analysis.continual_metrics import (
    BlockEndAcrossRuns,
    Curve,
    RunEvaluation,
    across_runs,
    evaluate_run,
)
from dpa_analysis.detection_scoring import LabelScore, score_labels
from dpa_analysis.over_runs import CI_LEVEL, CI_RESAMPLES, Estimate, difference, estimate, verdict
from dpa_analysis.result_records import (
    BASELINE,
    OVERALL,
    PER_TASK,
    ExperimentResult,
    ExperimentSpec,
    LabelSummary,
    Metric,
    Protocol,
    RecheckCells,
    SettingResult,
)
from dpa_analysis.results_markdown import experiment_markdown, methods_lines, readme_lines, summary_lines
from dpa_analysis.run_archive import (
    finished_evaluations,
    finished_task_changes,
    read_config,
    read_training,
    run_status,
)
from dpa_msgs_py import contract
from dpa_msgs_py.record_log import read_rechecks
from dpa_msgs_py.records import Recheck, task_label
from dpa_msgs_py.task_schedule import TaskSchedule

# A setting `ref-<task>` holds single-task reference runs of that task (one block, from
# scratch): not a row of the tables, but what the other settings' forward transfer is against.
REFERENCE_PREFIX = "ref-"
ANCHOR_PARAMETERS = ("anchor.lam", "anchor.schedule", "anchor.kl_target", "anchor.kl_step")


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


def _sim_blocks(config: dict) -> list[str]:
    """The sim's explicit blocks of a run (none in runs from before the sim had them)."""
    return config[contract.SIM_NODE.name].get("blocks", [])


def blocks_of(config: dict) -> list[tuple[str, int]]:
    """(task, start env-step) of every block the sim's schedule made in the run."""
    sim, learner = config[contract.SIM_NODE.name], config[contract.LEARNER_NODE.name]
    schedule = TaskSchedule.of(sim["tasks"], sim["initial_task"], sim["switch_every"], _sim_blocks(config))
    return schedule.blocks_until(learner["total_env_steps"])


def _protocol(config: dict) -> Protocol:
    sim, learner = config[contract.SIM_NODE.name], config[contract.LEARNER_NODE.name]
    return Protocol(
        tasks=sim["tasks"],
        initial_task=sim["initial_task"],
        switch_every=sim["switch_every"],
        total_env_steps=learner["total_env_steps"],
        num_envs=sim["num_envs"],
        eval_every=learner["eval_every"],
        blocks=len(blocks_of(config)),
        explicit_blocks=_sim_blocks(config),
    )


def read_run_folder(path: Path, setting: str, references: dict[str, Curve] | None = None) -> RunFolder | None:
    """A finished run's folder, evaluated (forward transfer against `references`, per task);
    None when it has not finished (or is not a run). StateFileError, or RecordLogError, for a
    finished run with a file that cannot be read."""
    status = run_status(path)
    if status is None or not status.finished:
        return None
    config = read_config(path)
    seed = int(path.name.removeprefix("seed-"))
    evaluations = finished_evaluations(path, config)
    blocks = blocks_of(config)
    evaluation = evaluate_run(path.name, evaluations, blocks, references)
    final = max((e.env_steps for e in evaluations), default=None)
    last = [e for e in evaluations if e.deterministic and e.env_steps == final]
    training = read_training(path)
    labels = None
    if config[contract.LEARNER_NODE.name].get("task_source") == "detector":
        changes = finished_task_changes(path)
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


def _rechecks(runs: Sequence[RunFolder]) -> dict[str, RecheckCells]:
    """Per machine that reran cells (`dpa recheck`), the cells whose first evaluations came out
    the same and those that did not, by each cell's last recheck there."""
    last: dict[tuple[str, str], Recheck] = {}
    for run in runs:
        for check in run.rechecks:
            if check.compared:  # a rerun stopped before the first evaluation checked nothing
                last[("; ".join(check.machines), f"{run.setting}/seed-{run.seed}")] = check
    out: dict[str, RecheckCells] = {}
    for (machine, cell), check in sorted(last.items()):
        cells = out.setdefault(machine, RecheckCells())
        (cells.same if check.same else cells.different).append(cell)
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


def _labels(scores: list[tuple[int, LabelScore]]) -> LabelSummary:
    """The label scores of a setting's runs, summed, and each run's."""
    delays = [d for _, s in scores for d in s.delays]

    def total(key: str) -> int:
        return sum(getattr(s, key) for _, s in scores)

    return LabelSummary(
        switches=total("switches"),
        false_alarms=total("false_alarms"),
        returns=total("returns"),
        returns_relabelled=total("returns_relabelled"),
        new_bodies=total("new_bodies"),
        new_bodies_new_label=total("new_bodies_new_label"),
        detected=len(delays),
        delay_median=float(np.median(delays)) if delays else None,
        delay_max=max(delays, default=None),
        per_run=scores,
    )


def setting_result(runs: Sequence[RunFolder]) -> SettingResult:
    """A setting's runs over their seeds: every metric's mean and bootstrap CI, the curves."""
    together = across_runs([r.evaluation for r in runs])
    overall = {
        "average_performance": together.average_performance,
        "train_flip_share": estimate([r.train_flip_share for r in runs]),
        "final_flip_share": estimate([r.final_flip_share for r in runs]),
    }
    scores = [(r.seed, r.labels) for r in runs if r.labels is not None]
    return SettingResult(
        seeds=[r.seed for r in runs],
        anchor={
            k.removeprefix("anchor."): v
            for k, v in runs[0].config[contract.LEARNER_NODE.name].items()
            if k in ANCHOR_PARAMETERS
        },
        warm_starts=[r.warm_starts for r in runs],
        per_task={
            kind.key: {task: Metric(e) for task, e in together.per_task.get(kind.key, {}).items()}
            for kind in PER_TASK
        },
        overall={kind.key: Metric(overall[kind.key]) for kind in OVERALL},
        task_means=together.task_means,
        curves=together.curves,
        labels=_labels(scores) if scores else None,
        block_ends=together.block_ends,
    )


def experiment_results(folder: Path, first: str = BASELINE) -> ExperimentResult:
    """The experiment's results, setting `first` first, before `compare_settings` adds the
    comparisons."""
    settings, references = read_experiment(folder, first)
    every_run = [r for runs in (*settings.values(), *references.values()) for r in runs]
    return ExperimentResult(
        folder=str(folder),
        protocol=_protocol(next(iter(settings.values()))[0].config),
        commits=sorted({r.commit for r in every_run}),
        # a seed repeats its numbers only on the same kind of machine (run_status.machines)
        machines={
            m: sum(m in r.machines for r in every_run)
            for m in sorted({m for r in every_run for m in r.machines})
        },
        runs_without_machine=sum(not r.machines for r in every_run),
        rechecks=_rechecks(every_run),
        # runs by float kernels: portable ones repeat on any x86-64 CPU (dpa_runtime.float_kernels)
        float_kernels=dict(
            Counter(
                r.config[contract.LEARNER_NODE.name].get("float_kernels", contract.FLOAT_KERNELS_NATIVE)
                for r in every_run
            )
        ),
        wall_hours=sum(r.wall_s for r in every_run) / 3600,
        references={name: [r.seed for r in runs] for name, runs in references.items()},
        settings={name: setting_result(runs) for name, runs in settings.items()},
    )


def _compare(metric: Metric, base: Metric, higher_is_better: bool, share: bool) -> None:
    diff = difference(base.estimate.values, metric.estimate.values, share)
    metric.vs_baseline, metric.verdict = diff, verdict(diff, higher_is_better)


def compare_settings(result: ExperimentResult, baseline: str, base: SettingResult | None) -> None:
    """Each setting of `result` but the baseline itself against the baseline's `base` (of this
    experiment or another), metric by metric: fills in each metric's difference of the means
    with its 95 % CI, and its verdict. `base` None: nothing to compare with (its runs have not
    finished)."""
    result.baseline = baseline
    if base is None:
        return
    result.baseline_seeds = base.seeds
    for entry in result.settings.values():
        if entry is base:
            continue
        for kind in PER_TASK:
            for task, metric in entry.per_task[kind.key].items():
                theirs = base.per_task.get(kind.key, {}).get(task)
                if theirs is not None:
                    _compare(metric, theirs, kind.higher_is_better, kind.share)
        for kind in OVERALL:
            metric, theirs = entry.overall[kind.key], base.overall[kind.key]
            if metric.estimate is not None and theirs.estimate is not None:
                _compare(metric, theirs, kind.higher_is_better, kind.share)


def not_run(planned: dict[str, list[int]], result: ExperimentResult) -> dict[str, list[int]]:
    """The (setting, seed) cells of the planned grid that have no finished run here."""
    finished = {name: s.seeds for name, s in result.settings.items()} | result.references
    missing = {name: [n for n in seeds if n not in finished.get(name, [])] for name, seeds in planned.items()}
    return {name: seeds for name, seeds in missing.items() if seeds}


def resolve_baseline(
    spec: ExperimentSpec, results: dict[str, ExperimentResult]
) -> tuple[SettingResult | None, str]:
    """The baseline's setting (None when it has no finished run) and, when there is none, why."""
    experiment, _, setting = spec.baseline.rpartition("/")
    experiment = experiment or spec.name
    if experiment not in results:
        return (
            None,
            f"its baseline {spec.baseline} is in experiment {experiment}, which this report leaves out",
        )
    entry = results[experiment].settings.get(setting)
    return entry, "" if entry is not None else f"the baseline {spec.baseline} has no finished run"


# --- results.json: the records as JSON ---------------------------------------------------------


def _estimate_json(e: Estimate | None) -> dict | None:
    if e is None:
        return None
    return {"mean": e.mean, "ci_low": e.ci_low, "ci_high": e.ci_high, "runs": e.runs, "values": e.values}


def _metric_json(m: Metric) -> dict:
    out: dict = {"estimate": _estimate_json(m.estimate)}
    if m.compared:
        out["vs_baseline"], out["verdict"] = _estimate_json(m.vs_baseline), m.verdict
    return out


def _labels_json(labels: LabelSummary) -> dict:
    out = {f.name: getattr(labels, f.name) for f in dataclasses.fields(labels) if f.name != "per_run"}
    out["per_run"] = [{"seed": seed, **dataclasses.asdict(s)} for seed, s in labels.per_run]
    return out


def _protocol_json(p: Protocol) -> dict:
    out = dataclasses.asdict(p)
    if not p.explicit_blocks:  # a schedule of switch_every: the fields say it
        del out["explicit_blocks"]
    return out


def _block_ends_json(rows: list[BlockEndAcrossRuns]) -> list[dict]:
    return [
        {
            "block": row.block,
            "trained": row.trained,
            "returns": {task: _estimate_json(e) for task, e in row.returns.items()},
        }
        for row in rows
    ]


def _setting_json(s: SettingResult, protocol: Protocol) -> dict:
    out: dict = {
        "seeds": s.seeds,
        "anchor": s.anchor,
        "average_performance": _estimate_json(s.overall["average_performance"].estimate),
        "train_flip_share": _estimate_json(s.overall["train_flip_share"].estimate),
        "warm_starts": s.warm_starts,
        "final_flip_share": _estimate_json(s.overall["final_flip_share"].estimate),
        "metrics": {key: {t: _metric_json(m) for t, m in tasks.items()} for key, tasks in s.per_task.items()},
        "task_means": {key: _estimate_json(e) for key, e in s.task_means.items()},
        "curves": {
            task: [
                {"env_steps": t, "mean": e.mean, "ci_low": e.ci_low, "ci_high": e.ci_high} for t, e in points
            ]
            for task, points in s.curves.items()
        },
    }
    if protocol.shows_block_ends:
        out["block_ends"] = _block_ends_json(s.block_ends)
    if s.labels is not None:
        out["labels"] = _labels_json(s.labels)
    for key, m in s.overall.items():
        if m.compared:
            out[f"{key}_vs_baseline"], out[f"{key}_verdict"] = _estimate_json(m.vs_baseline), m.verdict
    return out


def experiment_json(r: ExperimentResult) -> dict:
    """An experiment's entry in results.json."""
    out: dict = {
        "folder": r.folder,
        "protocol": _protocol_json(r.protocol),
        "commits": r.commits,
        "machines": r.machines,
        "runs_without_machine": r.runs_without_machine,
        "rechecks": {machine: dataclasses.asdict(cells) for machine, cells in r.rechecks.items()},
        "float_kernels": r.float_kernels,
        "wall_hours": r.wall_hours,
        "references": r.references,
        "settings": {name: _setting_json(s, r.protocol) for name, s in r.settings.items()},
    }
    if r.not_run is not None:
        out["not_run"] = r.not_run
    out["baseline"] = r.baseline
    if r.baseline_seeds is not None:
        out["baseline_seeds"] = r.baseline_seeds
    return out


# --- writing the report -----------------------------------------------------------------------


# What the report shows of an experiment's final policies: (experiment name, its folder, the
# settings to show) -> the README's lines. `dpa report` renders them (dpa_bringup.policy_figures);
# this package draws no frames.
PolicyFigures = Callable[[str, Path, list[str]], list[str]]


def pictured(spec: ExperimentSpec, result: ExperimentResult, found: Answers | None) -> list[str]:
    """The settings whose final policies the report draws: the baseline and the chosen ones; where
    the rules choose none (a control experiment, another experiment's baseline, too few seeds, no
    setting better), every setting, since each difference is then the question."""
    chosen = found.chosen if found is not None and spec.choose and "/" not in spec.baseline else []
    others = chosen or list(result.settings)
    return [s for s in dict.fromkeys([spec.baseline, *others]) if s in result.settings]


def write_results(
    experiments: Sequence[ExperimentSpec],
    out: Path,
    command: str,
    notes: str = "",
    policy_figures: PolicyFigures | None = None,
) -> Path:
    """results.json, <name>_curves.png per experiment and README.md in `out`; the README's path.
    Every experiment is read before any is compared: a baseline may be another experiment's.
    With `policy_figures`, each experiment's section ends with what its baseline's and its
    chosen settings' final policies do."""
    from dpa_analysis.plots import plot_settings

    results = {
        spec.name: experiment_results(spec.folder, spec.baseline.rpartition("/")[2]) for spec in experiments
    }
    out.mkdir(parents=True, exist_ok=True)  # once every run has been read: a refused report writes nothing
    sections, summary = [], []
    for spec in experiments:
        result = results[spec.name]
        if spec.planned is not None:
            result.not_run = not_run(spec.planned, result)
        base, no_baseline = resolve_baseline(spec, results)
        compare_settings(result, spec.baseline, base)
        found = answers(result, spec.choose)
        figure = f"{spec.name}_curves.png"
        plot_settings(result, f"Experiment {spec.name}", out / figure)
        sections += experiment_markdown(spec, result, figure, found, no_baseline) + [""]
        if policy_figures is not None:
            sections += policy_figures(spec.name, spec.folder, pictured(spec, result, found)) + [""]
        if found:
            summary += summary_lines(spec.name, result, found)
    doc = {
        "generated_by": command,
        "ci": f"{CI_LEVEL:.0%} bootstrap over seeds, {CI_RESAMPLES} resamples",
        "ci_of_differences": f"{CI_LEVEL:.0%} Welch's t",
        "experiments": {name: experiment_json(result) for name, result in results.items()},
    }
    (out / "results.json").write_text(json.dumps(doc, indent=1) + "\n")
    readme = out / "README.md"
    readme.write_text("\n".join(readme_lines(command, summary, methods_lines(results), sections, notes)))
    return readme
