"""Writing an Analysis: summary.md (Markdown tables and definitions), summary.json, the plots;
and a sweep's table of its settings (sweep.md)."""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import dpa_analysis.formatting as fmt
from dpa_analysis.bag_reading import RunData
from dpa_analysis.continual_metrics import RunEvaluation
from dpa_analysis.metrics import AcrossRuns, Analysis, RunSummary, last_returns
from dpa_analysis.over_runs import spread
from dpa_msgs_py import contract

DEFAULT_ROLLING = 20  # episodes in the plotted rolling mean


def _finite(value: Any) -> Any:
    """JSON has no NaN or Infinity: they become null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


def to_json(record: Any) -> dict:
    """A record of this module as JSON data: of an Analysis (summary.json) every summary, not the
    records it was computed from."""
    data = dataclasses.asdict(record)
    return _finite({f.name: data[f.name] for f in dataclasses.fields(record) if f.name != "data"})


DEFINITIONS_MD = """\
## Definitions

* **Blocks**: episodes in order of the env-step at which they ended, split where their task
  changes (the sim cuts every episode at a switch). A block starts at the switch point (block 0:
  at its first episode's start) and ends at its last episode.
* **Return**: the unshaped episode return (run + ctrl). *first W* / *last W*: mean over the
  first / last W episodes of the block, just after / just before a switch. Episodes cut short
  by a switch (not terminated, shorter than the run's longest) are left out of all return
  means: *(cut)* counts them.
* **Forgetting (training episodes)**: for every block returning to task i, (last-W mean of the
  previous block of task i) - (first-W mean of this block); averaged per task. Positive:
  forgotten; negative: backward transfer. The evaluation's measures below are the better ones.
* **p_i(t)** (evaluation, /dpa/eval): the deterministic policy's mean unshaped return on task
  i's body at training env-step t; block k owns the evaluations with s_k < t <= s_(k+1), and
  "at the end of a block" is its last evaluation.
* **Forgetting (evaluation)** of task i for every block b training another task after a block
  of i: p_i(end of that block of i) - p_i(end of b) (Continual World's F_i at every return);
  *worst*: with the lowest p_i during b. **Retention**: p_i(end of b) / p_i(end of the block of
  i), and its worst case. **Average performance**: the mean over tasks of p_i at the last
  evaluation. **Forward transfer** of task i over its first block, against a single-task
  reference run (`dpa analyse --reference`): FT = (AUC - AUC_ref) / (1 - AUC_ref), AUCs of
  p_i / p_ref(end of the span) by the trapezoid rule.
* **Across runs (evaluation)**: mean [95 % bootstrap CI] over runs (percentile, 10,000
  resamples, seeded).
* **Detection** per method: switch k at s_k is detected by the method's first event e with
  s_k < e <= s_(k+1) (the last window is open-ended); delay = e - s_k env-steps. Other events
  are false alarms. Recall = detected / switches.
* **Flips**: flipped episodes / episodes; flip events (not recoveries) per 1M env-steps.
* **Across runs**: mean ± sample std [min, max] (n = runs that have the value).
"""


def _block_lines(run: RunSummary) -> list[str]:
    out = [
        "| block | task | start | end | episodes (cut) | mean return | first W (after switch) "
        "| last W (before switch) | flipped | KL anchor | lambda |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for b in run.blocks:
        out.append(
            f"| {b.index} | {b.task} | {b.start_env_steps} | {b.end_env_steps} "
            f"| {b.episodes} ({b.cut_episodes}) | {fmt.number(b.return_mean)} "
            f"| {fmt.number(b.return_first_mean)} | {fmt.number(b.return_last_mean)} "
            f"| {fmt.percent(b.flipped_share)} | {fmt.number(b.kl_anchor_mean, 4)} "
            f"| {fmt.number(b.lambda_mean, 3)} |"
        )
    return out + [""]


def _forgetting_lines(run: RunSummary) -> list[str]:
    if not run.forgetting:
        return ["No return to an earlier task: no forgetting to measure.", ""]
    out = ["| task | block | previous block | before | after | forgetting |", "|---|---|---|---|---|---|"]
    out += [
        f"| {f.task} | {f.block} | {f.previous_block} | {fmt.number(f.before)} | {fmt.number(f.after)} "
        f"| {fmt.number(f.forgetting)} |"
        for f in run.forgetting
    ]
    per_task = ", ".join(f"{t} {fmt.number(v)}" for t, v in run.forgetting_per_task.items())
    return out + ["", "Forgetting per task: " + per_task, ""]


def _detection_lines(run: RunSummary) -> list[str]:
    if not run.detection:
        return [f"No events on {contract.TASK_CHANGE.name}."]
    out = [
        "| method | events | detected | recall | median delay | max delay | false alarms |",
        "|---|---|---|---|---|---|---|",
    ]
    return out + [
        f"| {d.method} | {d.events} | {d.detected}/{d.switches} | {fmt.number(d.recall, 2)} "
        f"| {fmt.number(d.median_delay, 0)} | {fmt.number(d.max_delay)} | {d.false_alarms} |"
        for d in run.detection.values()
    ]


def _run_lines(run: RunSummary) -> list[str]:
    """A run's section: its blocks, forgetting, detection, flips and what could not be read."""
    rate = f", median {run.env_steps_per_s_median:.0f} env-steps/s" if run.env_steps_per_s_median else ""
    out = [
        f"## Run {run.name}",
        "",
        f"{run.source}: {len(run.parts_read)} bag(s) read, {run.messages} messages, {run.episodes} episodes "
        f"from {run.num_envs} envs, {run.ppo_updates} PPO updates{rate}",
        "",
        *_block_lines(run),
        *_forgetting_lines(run),
        *_detection_lines(run),
    ]
    fr = run.flips
    out += [
        "",
        f"Flips: {fr.flipped_episodes}/{fr.episodes} episodes flipped "
        f"({fmt.percent(fr.flipped_share)}), {fr.flip_events} flip events "
        f"({fmt.number(fr.flips_per_million_steps)} per 1M env-steps), {fr.recoveries} recoveries.",
        "",
    ]
    if run.malformed:
        out += [f"Malformed (skipped): {run.malformed}", "", *(f"* {e}" for e in run.malformed_examples), ""]
    if run.warnings:
        out += ["Warnings:", "", *(f"* {m}" for m in run.warnings), ""]
    return out


def _across_runs_lines(ar: AcrossRuns) -> list[str]:
    out = [
        f"## Across runs ({', '.join(ar.runs)})",
        "",
        "| block | task | first W (after switch) | last W (before switch) | mean return | flipped |",
        "|---|---|---|---|---|---|",
    ]
    for b in ar.blocks:
        m = b.metrics
        out.append(
            f"| {b.index} | {b.task} | {fmt.spread(m.get('return_first_mean'))} "
            f"| {fmt.spread(m.get('return_last_mean'))} | {fmt.spread(m.get('return_mean'))} "
            f"| {fmt.spread(m.get('flipped_share'), 3)} |"
        )
    out.append("")
    out += [f"* forgetting {task}: {fmt.spread(s)}" for task, s in ar.forgetting_per_task.items()]
    for method, metrics in ar.detection.items():
        out.append(f"* {method}: " + "; ".join(f"{k} {fmt.spread(s, 2)}" for k, s in metrics.items()))
    out += [f"* {key}: {fmt.spread(s, 3)}" for key, s in ar.flips.items()]
    return out + [""]


def to_markdown(analysis: Analysis) -> str:
    runs = len(analysis.runs)
    out = [f"# DPA run analysis ({fmt.count(runs, 'run')}, W = {analysis.window})", ""]
    for run in analysis.runs:
        out += _run_lines(run)
    if analysis.across_runs is not None:
        out += _across_runs_lines(analysis.across_runs)
    out += evaluation_markdown(analysis)
    return "\n".join(out) + "\n" + DEFINITIONS_MD


EVAL_COLUMNS = (
    ("final", "p_i at the end", 1),
    ("forgetting_per_task", "forgetting", 1),
    ("worst_forgetting_per_task", "worst forgetting", 1),
    ("retention_per_task", "retention", 3),
    ("worst_retention_per_task", "worst retention", 3),
    ("forward_transfer", "forward transfer", 3),
    ("flipped_share", "flipped share", 3),
)
EVAL_HEADER = [
    "| task | " + " | ".join(title for _, title, _ in EVAL_COLUMNS) + " |",
    "|---" * (len(EVAL_COLUMNS) + 1) + "|",
]


def _evaluated_run_lines(run: RunEvaluation) -> list[str]:
    out = [
        f"### {run.name}: {run.evaluations} policies evaluated, average performance "
        f"{fmt.number(run.average_performance)}",
        "",
        *EVAL_HEADER,
    ]
    for task in run.curves:
        cells = [fmt.number(getattr(run, key).get(task), digits) for key, _, digits in EVAL_COLUMNS]
        out.append(f"| {task} | " + " | ".join(cells) + " |")
    out.append("")
    if run.forgetting:
        out += [
            "| task | while training (block) | since block | before | after | lowest | forgetting "
            "| retention |",
            "|---|---|---|---|---|---|---|---|",
        ]
        out += [
            f"| {f.task} | {f.trained} ({f.block}) | {f.since} | {fmt.number(f.before)} "
            f"| {fmt.number(f.after)} | {fmt.number(f.lowest)} | {fmt.number(f.forgetting)} "
            f"| {fmt.number(f.retention, 3)} |"
            for f in run.forgetting
        ]
        out.append("")
    return out


def evaluation_markdown(analysis: Analysis) -> list[str]:
    """The evaluation's tables: per run, then across runs (mean and 95 % bootstrap CI)."""
    if not analysis.evaluation:
        return [f"No evaluations on {contract.EVAL.name}: no continual-learning metrics.", ""]
    out = ["## Evaluation (every task, all along)", ""]
    for run in analysis.evaluation:
        out += _evaluated_run_lines(run)
    ar = analysis.evaluation_across_runs
    if ar is not None:
        out += [
            f"### Across runs ({', '.join(ar.runs)}): mean [95 % bootstrap CI]",
            "",
            f"Average performance: {fmt.estimate(ar.average_performance, 1, runs=True, missing=fmt.MISSING)}",
            "",
            *EVAL_HEADER,
        ]
        for task in ar.curves:
            cells = [
                fmt.estimate(ar.per_task[key].get(task), digits, runs=True, missing=fmt.MISSING)
                for key, _, digits in EVAL_COLUMNS
            ]
            out.append(f"| {task} | " + " | ".join(cells) + " |")
        out.append("")
    return out


def closing_lines(analysis: Analysis) -> list[str]:
    """What a run's last lines say: forgetting and retention per task, from the evaluation."""
    lines = []
    for run in analysis.evaluation:
        for task in run.curves:
            lines.append(
                f"{task}: evaluated return at the end {fmt.number(run.final.get(task))}, forgetting "
                f"{fmt.number(run.forgetting_per_task.get(task))} "
                f"(worst {fmt.number(run.worst_forgetting_per_task.get(task))}),"
                f" retention {fmt.number(run.retention_per_task.get(task), 3)}, flipped "
                f"{fmt.percent(run.flipped_share.get(task))}"
            )
    return lines


@dataclass
class RunHeadline:
    """The few numbers of a run that a sweep's table shows (sweep.json's `runs_summary`)."""

    name: str
    final_return_per_task: dict[str, float | None]  # the last-W mean of each task's last block
    forgetting_per_task: dict[str, float]
    flipped_share: float | None


def headline(run: RunSummary) -> RunHeadline:
    return RunHeadline(run.name, last_returns(run.blocks), run.forgetting_per_task, run.flips.flipped_share)


def _over_seeds(values: list[float | None], digits: int) -> str:
    """'mean +- sd' over the seeds that have a value ('n/a' if none do)."""
    s = spread(values)
    if s is None:
        return "n/a"
    return fmt.number(s.mean, digits) + ("" if s.std is None else f" +- {fmt.number(s.std, digits)}")


def sweep_table(settings: Mapping[str, Sequence[RunHeadline]]) -> str:
    """sweep.md: per setting of a sweep, its runs' final returns, forgetting and flips over seeds."""
    lines = [
        "# Sweep",
        "",
        "| setting | runs | final return per task (mean over seeds) | forgetting per task | flipped share |",
        "|---|---|---|---|---|",
    ]
    for name, heads in settings.items():
        tasks = sorted({t for h in heads for t in h.final_return_per_task})
        returns = [f"{t} {_over_seeds([h.final_return_per_task.get(t) for h in heads], 1)}" for t in tasks]
        forgetting = [f"{t} {_over_seeds([h.forgetting_per_task.get(t) for h in heads], 1)}" for t in tasks]
        flips = spread(h.flipped_share for h in heads)
        lines.append(
            f"| {name} | {len(heads)} | {', '.join(returns) or 'n/a'} | {', '.join(forgetting) or 'n/a'} "
            f"| {fmt.number(flips and flips.mean, 3, missing='n/a')} |"
        )
    lines += [
        "",
        "Final return: the mean over the last W episodes of each task's last block. Forgetting: see "
        "the per-setting summary.md (Continual World's F_i, for alternating tasks). +- is the sample "
        "standard deviation over seeds. Runs without a bag (in-process trials) are summarised by "
        "`dpa report` from their evaluations.",
        "",
    ]
    return "\n".join(lines)


def read_line(run: RunData) -> str:
    """One line on what was read from a run."""
    bad = sum(run.malformed.values())
    return (
        f"read {run.name}: {len(run.parts_read)} bag(s), {run.messages} messages, "
        f"{len(run.episodes)} episodes, "
        f"{len(run.changes)} task-change and {len(run.flips)} flip events, {len(run.stats)} PPO updates, "
        f"{len(run.evaluations)} evaluations" + (f", {bad} malformed statuses skipped" if bad else "")
    )


@dataclass
class ReportFiles:
    returns_plot: Path
    flips_plot: Path
    eval_plot: Path | None  # with evaluations
    summary_md: Path
    summary_json: Path


def write_report(analysis: Analysis, out: str | Path, rolling: int = DEFAULT_ROLLING) -> ReportFiles:
    """The plots, summary.md and summary.json of an Analysis, in folder `out`."""
    from dpa_analysis.plots import plot_evaluation, plot_flips, plot_returns  # matplotlib only when writing

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    eval_plot = out / "eval.png" if analysis.evaluation else None
    files = ReportFiles(
        out / "returns.png", out / "flips.png", eval_plot, out / "summary.md", out / "summary.json"
    )
    plot_returns(analysis.data, analysis.runs, files.returns_plot, rolling=rolling)
    if eval_plot is not None:
        plot_evaluation(analysis, eval_plot)
    plot_flips(analysis.data, analysis.runs, files.flips_plot)
    files.summary_md.write_text(to_markdown(analysis), encoding="utf-8")
    files.summary_json.write_text(json.dumps(to_json(analysis), indent=2) + "\n", encoding="utf-8")
    return files
