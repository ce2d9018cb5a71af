"""Writing an Analysis: summary.md (Markdown tables and definitions), summary.json, the plots."""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from dpa_analysis.bag_reading import RunData
from dpa_analysis.continual_metrics import Estimate
from dpa_analysis.metrics import Analysis, Spread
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


def to_json(analysis: Analysis) -> dict:
    """summary.json: every summary of the Analysis (not the records it was computed from)."""
    fields = (f.name for f in dataclasses.fields(analysis) if f.name != "data")
    return _finite({name: dataclasses.asdict(analysis)[name] for name in fields})


def _num(value: float | int | None, digits: int = 1) -> str:
    if value is None:
        return "-"
    if isinstance(value, int):
        return str(value)
    return f"{value:.{digits}f}"


def _pct(share: float | None) -> str:
    return "-" if share is None else f"{share:.1%}"


def _spread_text(s: Spread | None, digits: int = 1) -> str:
    if s is None:
        return "-"
    std = "" if s.std is None else f" ± {s.std:.{digits}f}"
    return f"{s.mean:.{digits}f}{std} [{s.min:.{digits}f}, {s.max:.{digits}f}] (n={s.runs})"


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


def to_markdown(analysis: Analysis) -> str:
    w = analysis.window
    out = [
        f"# DPA run analysis ({len(analysis.runs)} run{'s' if len(analysis.runs) != 1 else ''}, W = {w})",
        "",
    ]
    for run in analysis.runs:
        out += [
            f"## Run {run.name}",
            "",
            f"{run.source}: {len(run.parts_read)} bag(s) read, {run.messages} messages, "
            f"{run.episodes} episodes "
            f"from {run.num_envs} envs, {run.ppo_updates} PPO updates"
            + (
                f", median {run.env_steps_per_s_median:.0f} env-steps/s" if run.env_steps_per_s_median else ""
            ),
            "",
        ]
        out += [
            "| block | task | start | end | episodes (cut) | mean return | first W (after switch) "
            "| last W (before switch) | flipped | KL anchor | lambda |",
            "|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for b in run.blocks:
            out.append(
                f"| {b.index} | {b.task} | {b.start_env_steps} | {b.end_env_steps} "
                f"| {b.episodes} ({b.cut_episodes}) | {_num(b.return_mean)} | {_num(b.return_first_mean)} "
                f"| {_num(b.return_last_mean)} "
                f"| {_pct(b.flipped_share)} | {_num(b.kl_anchor_mean, 4)} | {_num(b.lambda_mean, 3)} |"
            )
        out.append("")
        if run.forgetting:
            out += [
                "| task | block | previous block | before | after | forgetting |",
                "|---|---|---|---|---|---|",
            ]
            out += [
                f"| {f.task} | {f.block} | {f.previous_block} | {_num(f.before)} | {_num(f.after)} "
                f"| {_num(f.forgetting)} |"
                for f in run.forgetting
            ]
            out += [
                "",
                "Forgetting per task: "
                + ", ".join(f"{t} {_num(v)}" for t, v in run.forgetting_per_task.items()),
                "",
            ]
        else:
            out += ["No return to an earlier task: no forgetting to measure.", ""]
        if run.detection:
            out += [
                "| method | events | detected | recall | median delay | max delay | false alarms |",
                "|---|---|---|---|---|---|---|",
            ]
            out += [
                f"| {d.method} | {d.events} | {d.detected}/{d.switches} | {_num(d.recall, 2)} "
                f"| {_num(d.median_delay, 0)} | {_num(d.max_delay)} | {d.false_alarms} |"
                for d in run.detection.values()
            ]
        else:
            out.append(f"No events on {contract.TASK_CHANGE.name}.")
        fr = run.flips
        out += [
            "",
            f"Flips: {fr.flipped_episodes}/{fr.episodes} episodes flipped "
            f"({_pct(fr.flipped_share)}), {fr.flip_events} flip events "
            f"({_num(fr.flips_per_million_steps)} per 1M env-steps), {fr.recoveries} recoveries.",
            "",
        ]
        if run.malformed:
            out += (
                [f"Malformed (skipped): {run.malformed}", ""]
                + [f"* {e}" for e in run.malformed_examples]
                + [""]
            )
        if run.warnings:
            out += ["Warnings:", ""] + [f"* {m}" for m in run.warnings] + [""]
    ar = analysis.across_runs
    if ar is not None:
        out += [
            f"## Across runs ({', '.join(ar.runs)})",
            "",
            "| block | task | first W (after switch) | last W (before switch) | mean return | flipped |",
            "|---|---|---|---|---|---|",
        ]
        for b in ar.blocks:
            m = b.metrics
            out.append(
                f"| {b.index} | {b.task} | {_spread_text(m.get('return_first_mean'))} "
                f"| {_spread_text(m.get('return_last_mean'))} | {_spread_text(m.get('return_mean'))} "
                f"| {_spread_text(m.get('flipped_share'), 3)} |"
            )
        out.append("")
        for task, s in ar.forgetting_per_task.items():
            out.append(f"* forgetting {task}: {_spread_text(s)}")
        for method, metrics in ar.detection.items():
            out.append(f"* {method}: " + "; ".join(f"{k} {_spread_text(s, 2)}" for k, s in metrics.items()))
        for key, s in ar.flips.items():
            out.append(f"* {key}: {_spread_text(s, 3)}")
        out.append("")
    out += evaluation_markdown(analysis)
    return "\n".join(out) + "\n" + DEFINITIONS_MD


def _estimate_text(e: Estimate | None, digits: int = 1) -> str:
    if e is None:
        return "-"
    ci = "" if e.ci_low is None else f" [{e.ci_low:.{digits}f}, {e.ci_high:.{digits}f}]"
    return f"{e.mean:.{digits}f}{ci} (n={e.runs})"


EVAL_COLUMNS = (
    ("final", "p_i at the end", 1),
    ("forgetting_per_task", "forgetting", 1),
    ("worst_forgetting_per_task", "worst forgetting", 1),
    ("retention_per_task", "retention", 3),
    ("worst_retention_per_task", "worst retention", 3),
    ("forward_transfer", "forward transfer", 3),
    ("flipped_share", "flipped share", 3),
)


def evaluation_markdown(analysis: Analysis) -> list[str]:
    """The evaluation's tables: per run, then across runs (mean and 95 % bootstrap CI)."""
    if not analysis.evaluation:
        return [f"No evaluations on {contract.EVAL.name}: no continual-learning metrics.", ""]
    header = "| task | " + " | ".join(title for _, title, _ in EVAL_COLUMNS) + " |"
    rule = "|---" * (len(EVAL_COLUMNS) + 1) + "|"
    out = ["## Evaluation (every task, all along)", ""]
    for run in analysis.evaluation:
        out += [
            f"### {run.name}: {run.evaluations} policies evaluated, average performance "
            f"{_num(run.average_performance)}",
            "",
            header,
            rule,
        ]
        for task in run.curves:
            out.append(
                f"| {task} | "
                + " | ".join(_num(getattr(run, key).get(task), digits) for key, _, digits in EVAL_COLUMNS)
                + " |"
            )
        out.append("")
        if run.forgetting:
            out += [
                "| task | while training (block) | since block | before | after | lowest | forgetting "
                "| retention |",
                "|---|---|---|---|---|---|---|---|",
            ]
            out += [
                f"| {f.task} | {f.trained} ({f.block}) | {f.since} | {_num(f.before)} | {_num(f.after)} "
                f"| {_num(f.lowest)} | {_num(f.forgetting)} | {_num(f.retention, 3)} |"
                for f in run.forgetting
            ]
            out.append("")
    ar = analysis.evaluation_across_runs
    if ar is not None:
        out += [
            f"### Across runs ({', '.join(ar.runs)}): mean [95 % bootstrap CI]",
            "",
            f"Average performance: {_estimate_text(ar.average_performance)}",
            "",
            header,
            rule,
        ]
        for task in ar.curves:
            out.append(
                f"| {task} | "
                + " | ".join(
                    _estimate_text(ar.per_task[key].get(task), digits) for key, _, digits in EVAL_COLUMNS
                )
                + " |"
            )
        out.append("")
    return out


def closing_lines(analysis: Analysis) -> list[str]:
    """What a run's last lines say: forgetting and retention per task, from the evaluation."""
    lines = []
    for run in analysis.evaluation:
        for task in run.curves:
            lines.append(
                f"{task}: evaluated return at the end {_num(run.final.get(task))}, forgetting "
                f"{_num(run.forgetting_per_task.get(task))} "
                f"(worst {_num(run.worst_forgetting_per_task.get(task))}),"
                f" retention {_num(run.retention_per_task.get(task), 3)}, flipped "
                f"{_pct(run.flipped_share.get(task))}"
            )
    return lines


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
