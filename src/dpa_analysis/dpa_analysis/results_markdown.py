"""The results README in Markdown: an experiment's section (protocol, table, comparisons,
answers), its lines in "In short", and the page around them; read from the records only."""

from __future__ import annotations

from collections.abc import Callable

import dpa_analysis.formatting as fmt
from dpa_analysis.answers import Answers
from dpa_analysis.formatting import count, plural
from dpa_analysis.over_runs import Estimate
from dpa_analysis.result_records import (
    OVERALL,
    PER_TASK,
    ExperimentResult,
    ExperimentSpec,
    Protocol,
    SettingResult,
)
from dpa_msgs_py import contract

INTRODUCTION = (
    "from the finished runs in those folders (sweeps or their archives); every number below is read "
    "from [results.json](results.json). Definitions of the metrics: `dpa_analysis.continual_metrics` "
    "(forgetting is positive when a task's return fell while another was trained, negative "
    "when it rose; retention is the return after / before; average performance the mean over "
    "tasks of the last evaluation; CIs are over seeds). The tables' intervals are 95 % "
    "percentile bootstrap intervals over seeds; with 3 and 5 seeds they held the true mean of "
    "simulated normal samples in only about 73 % and 83 % of cases, so read them as narrower "
    "than 95 %. Every difference from a baseline, and so every verdict and answer, uses "
    "Welch's t interval instead, which claimed an effect between samples of one "
    "distribution in 3-6 % of cases where the bootstrap did in 13-24 % "
    "(`scripts/verdict_null_rate.py`)."
)
IN_SHORT = (
    "Each experiment's choice by the rules of `dpa_analysis.answers`, with the chosen "
    "setting's whole answer (mean difference from the baseline [95 % CI, Welch's t]); its section "
    "below has the evidence, and the seeds not run yet."
)

METHODS = (
    "Every setting of the experiments that switch tasks against a baseline of their own, "
    "experiment by experiment, as Continual World's table of methods gives them: average "
    "performance (higher is better), forgetting as the mean over the tasks (lower is better) "
    "and forward transfer as the mean over the tasks with reference runs (higher is better); "
    "mean over seeds [95 % bootstrap CI] (n=seeds). Each setting's differences from the "
    "baseline, with Welch's intervals, are in its experiment's section."
)
# The table of methods: a metric's title, its digits, and its estimate of a setting.
METHOD_METRICS: tuple[tuple[str, int, Callable[[SettingResult], Estimate | None]], ...] = (
    ("average performance", 0, lambda s: s.overall["average_performance"].estimate),
    ("forgetting", 0, lambda s: s.task_means["forgetting_per_task"]),
    ("forward transfer", 2, lambda s: s.task_means["forward_transfer"]),
)


def _machines_line(result: ExperimentResult) -> str:
    """Where the runs ran: with native float kernels the same seed gives the same numbers only
    on the same kind of CPU; portable ones do not depend on the x86-64 CPU."""
    ran = [f"{m} ({count(n, 'run')})" for m, n in result.machines.items()]
    if result.runs_without_machine:
        ran.append(f"not recorded for {count(result.runs_without_machine, 'run')} (older code)")
    portable = result.float_kernels.get(contract.FLOAT_KERNELS_PORTABLE, 0)
    native = result.float_kernels.get(contract.FLOAT_KERNELS_NATIVE, 0)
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
    for machine, cells in result.rechecks.items():
        checked = len(cells.same) + len(cells.different)
        line += (
            f" Rerun by `dpa recheck` on {machine}: {len(cells.same)} of {checked} cells gave their "
            "archived evaluations" + (f" (not {', '.join(cells.different)})" if cells.different else "") + "."
        )
    return line


def _sequence(p: Protocol) -> str:
    """The tasks in the order they are trained: 'a <-> b' for two in turn, 'a -> b -> c' for more
    (or for blocks), 'a alone' without a switch."""
    cycle = p.schedule.cycle
    if not cycle:
        return f"{p.initial_task} alone"
    if len(cycle) == 2 and not p.explicit_blocks:
        return " <-> ".join(p.tasks)
    return " -> ".join(b.task for b in cycle)


def _protocol_line(p: Protocol) -> str:
    if p.explicit_blocks:
        blocks = " -> ".join(f"{b.task} {b.length:,}" for b in p.schedule.cycle)
        schedule = f"blocks {blocks} env-steps, then again from the first"
        evaluated = "every task evaluated every {:,} env-steps and at every switch"
    elif p.switch_every:
        turn = "" if len(p.tasks) == 2 else " in turn"
        schedule = f"tasks {_sequence(p)}{turn}, a switch every {p.switch_every:,} env-steps"
        evaluated = "every task evaluated every {:,} env-steps and at every switch"
    else:
        schedule = f"task {p.initial_task} only (no switch)"
        evaluated = "evaluated every {:,} env-steps"
    return (
        f"* Protocol: {schedule}, {p.total_env_steps:,} env-steps per run "
        f"({count(p.blocks, 'block')}), "
        f"{p.num_envs} envs, {evaluated.format(p.eval_every)} (deterministic policy, unshaped return)."
    )


def _commands_lines(spec: ExperimentSpec, result: ExperimentResult) -> list[str]:
    """How to run the experiment again, and one of its cells."""
    folder = result.folder
    return [
        f"* Experiment file: `{spec.config or 'not given'}`; the sweep: "
        f"`dpa sweep --config {spec.config or 'FILE'} --out OUT` (run again, it goes on where it "
        f"stopped), then `dpa archive OUT {folder}` (its finished runs to those read here).",
        f"* One cell again: `dpa train --config {folder}/<setting>/seed-<n>.yaml "
        f"--out OUT/<setting>/seed-<n>` (the file the sweep wrote for that run), then "
        f"`dpa archive OUT {folder}` says whether its numbers are the archived ones; "
        f"`dpa recheck {folder} <setting>/seed-<n>` reruns its first "
        f"{contract.RECHECK_STEPS:,} env-steps (a minute) and compares those evaluations.",
    ]


def _table_lines(result: ExperimentResult) -> list[str]:
    """Every setting's metrics over its seeds, mean [95 % bootstrap CI]."""
    settings = result.settings
    # A column no setting has a value for (forward transfer without reference runs) is left out.
    columns = [
        (kind, t)
        for kind in PER_TASK
        for t in result.protocol.tasks
        if any(t in s.per_task.get(kind.key, {}) for s in settings.values())
    ]
    header = ["setting", "seeds", *(f"{kind.title} {t}" for kind, t in columns)]
    header += [kind.title for kind in OVERALL]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for name, s in settings.items():
        row = [name, str(len(s.seeds))]
        for kind, t in columns:
            metric = s.per_task[kind.key].get(t)
            row.append(fmt.estimate(metric.estimate if metric else None, kind.digits))
        row += [fmt.estimate(s.overall[kind.key].estimate, kind.digits) for kind in OVERALL]
        lines.append("| " + " | ".join(row) + " |")
    return lines


def experiment_markdown(
    spec: ExperimentSpec, result: ExperimentResult, figure: str, found: Answers | None, no_baseline: str = ""
) -> list[str]:
    settings = result.settings
    runs = ", ".join(f"{n} {plural(len(s.seeds), 'seed')} {s.seeds}" for n, s in settings.items())
    lines = [
        f"## Experiment {spec.name}",
        "",
        _protocol_line(result.protocol),
        f"* Runs: {runs}; {fmt.number(result.wall_hours, 1)} h of one core in all; "
        f"code {', '.join(result.commits)}.",
        _machines_line(result),
        *_commands_lines(spec, result),
        *_reference_lines(result),
        *_not_run_lines(result),
        "",
        f"![evaluated returns]({figure})",
        "",
        "Mean over seeds [95 % bootstrap CI]:",
        "",
        *_table_lines(result),
    ]
    warm = {name: s.warm_starts for name, s in settings.items() if any(s.warm_starts)}
    if warm:
        runs = "; ".join(f"{name} {counts}" for name, counts in warm.items())
        lines += ["", f"Rollouts dropped by the warm start (per run, in the order of the seeds): {runs}."]
    if block_ends := _block_end_lines(result):
        lines += ["", *block_ends[:-1]]
    lines += ["", *label_lines(result), *conclusion_lines(result, no_baseline)]
    if found:
        lines += ["", *found.lines()]
    return lines


def _block_end_lines(result: ExperimentResult) -> list[str]:
    """Per setting, every task's evaluated return at the end of each block (with 3 or more
    tasks): what training each block did to every task."""
    if not result.protocol.shows_block_ends:
        return []
    tasks = result.protocol.tasks
    lines = [
        "Evaluated return of every task at the end of each block, mean over seeds (a row per "
        "block, in order, with the task it trained):",
        "",
    ]
    for name, s in result.settings.items():
        lines += [
            f"**{name}** ({count(len(s.seeds), 'seed')}):",
            "",
            "| block | trained | " + " | ".join(tasks) + " |",
            "|" + "---|" * (len(tasks) + 2),
        ]
        for row in s.block_ends:
            cells = [fmt.number(row.returns[t].mean, 0) if t in row.returns else fmt.MISSING for t in tasks]
            lines.append(f"| {row.block} | {row.trained} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def _reference_lines(result: ExperimentResult) -> list[str]:
    if not result.protocol.switches:
        return ["* Forward transfer: one task, no switch, so nothing to transfer to."]
    if not result.references:
        return ["* Forward transfer: no single-task reference runs (`ref-<task>` settings), so not computed."]
    refs = ", ".join(f"{name} seeds {seeds}" for name, seeds in result.references.items())
    return [
        f"* Forward transfer of a task over its first block, against the mean curve of its "
        f"single-task reference runs: {refs}."
    ]


def _not_run_lines(result: ExperimentResult) -> list[str]:
    missing = result.not_run
    if missing is None:  # no experiment file given: no grid to hold the runs against
        return []
    if not missing:
        return ["* Every run of the experiment file's grid (settings x seeds) is here."]
    cells = "; ".join(f"{name} {plural(len(seeds), 'seed')} {seeds}" for name, seeds in missing.items())
    return [f"* Not run, of the experiment file's grid (or not finished): {cells}."]


def label_lines(result: ExperimentResult) -> list[str]:
    """For the settings whose runs followed a detector: how its task labels fared."""
    lines = []
    for name, s in result.settings.items():
        t = s.labels
        if t is None:
            continue
        delay = (
            ""
            if t.delay_median is None
            else f" (delay median {t.delay_median:,.0f} env-steps, max {t.delay_max:,})"
        )
        returned = f"{t.returns_relabelled} of {t.returns}"
        share = f" ({fmt.percent(t.returns_relabelled / t.returns, 0)})" if t.returns else ""
        runs, alarms = count(len(t.per_run), "run"), count(t.false_alarms, "false alarm")
        lines.append(
            f"* **{name}** followed the detector's labels ({runs}): {t.detected} of "
            f"{t.switches} switches detected{delay}, {alarms}; {returned} returns "
            f"to a known body given that body's label back{share}; {t.new_bodies_new_label} of "
            f"{t.new_bodies} new bodies given a new label."
        )
    return lines + [""] if lines else []


def conclusion_lines(result: ExperimentResult, no_baseline: str = "") -> list[str]:
    """Each setting against the baseline, metric by metric: the difference of the means with
    its 95 % CI, and the verdict it supports."""
    baseline = result.baseline
    if no_baseline:
        return [f"Nothing compared: {no_baseline}."]
    others = {name: s for name, s in result.settings.items() if name != baseline}
    if not others:
        return [f"Only the baseline ({baseline}) has finished runs: no comparison yet."]
    lines = [f"Against the baseline {baseline}, difference of the means [95 % CI, Welch's t]:", ""]
    for name, s in others.items():
        compared = [
            (f"{kind.title} {task}", kind, metric)
            for kind in PER_TASK
            for task, metric in s.per_task.get(kind.key, {}).items()
        ]
        compared += [(kind.title, kind, s.overall[kind.key]) for kind in OVERALL]
        parts = [
            f"{title} {fmt.estimate(m.vs_baseline, kind.digits)}: {m.verdict}"
            for title, kind, m in compared
            if m.vs_baseline is not None
        ]
        lines.append(f"* **{name}** ({count(len(s.seeds), 'seed')}): " + "; ".join(parts) + ".")
    return lines


def summary_lines(name: str, result: ExperimentResult, found: Answers) -> list[str]:
    """One experiment in the report's "In short": its tasks, the choice, the answers shown."""
    head, *shown = found.summary()
    return [f"* **{name}** ({_sequence(result.protocol)}), {head}", *(f"  {line}" for line in shown)]


def methods_lines(results: dict[str, ExperimentResult]) -> list[str]:
    """The table of methods (see METHODS): a table per metric, a row per setting, a column per
    experiment that switches tasks against a baseline of its own; [] when none does."""
    shown = [(name, r) for name, r in results.items() if r.protocol.switches and "/" not in r.baseline]
    if not shown:
        return []
    settings = list(dict.fromkeys(s for _, r in shown for s in r.settings))
    lines = ["## Methods across experiments", "", METHODS, ""]
    for title, digits, of in METHOD_METRICS:
        lines += [
            f"**{title[0].upper()}{title[1:]}**:",
            "",
            "| setting | " + " | ".join(name for name, _ in shown) + " |",
            "|" + "---|" * (len(shown) + 1),
        ]
        for setting in settings:
            cells = [
                fmt.estimate(of(r.settings[setting]), digits, runs=True) if setting in r.settings else ""
                for _, r in shown
            ]
            lines.append(f"| {setting} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines


def readme_lines(
    command: str, summary: list[str], methods: list[str], sections: list[str], notes: str = ""
) -> list[str]:
    """The whole README: what made it, "In short" (when an experiment answered), the table of
    methods (`methods_lines`), the sections."""
    lines = [
        "# Results: does anchoring keep what was learned?",
        "",
        f"Generated by `{command}` {INTRODUCTION}",
        "",
    ]
    if summary:
        lines += ["## In short", "", IN_SHORT, "", *summary, ""]
    lines += methods
    lines += sections
    if notes:
        lines += [notes.rstrip(), ""]
    return lines
