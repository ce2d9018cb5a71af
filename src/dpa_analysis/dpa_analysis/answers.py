"""Each experiment's questions, answered in words from its comparisons with the baseline.

The rules are fixed here, not chosen per result:

* an effect is claimed only where the verdict of `over_runs.verdict` says so: the 95 % CI of
  the difference from the baseline excludes 0. Everything else is "no difference" (or "too
  few seeds" where a side has fewer than two);
* an answer with fewer than `ASKED_SEEDS` seeds on either side is marked provisional;
* with task switches, the questions are: does a setting forget less than the baseline, what
  does it cost in learning (final returns, average performance, forward transfer), and which
  setting to take: the one that forgets less on the most tasks without a worse average
  performance (ties: the larger mean reduction of forgetting, summed over tasks);
* with one task (the flip counter-measures), they are: does a setting flip less (evaluated
  and training flip share), at what return, and which to take: fewer evaluated flips and a
  final return that is not worse;
* against another experiment's setting (`EXPERIMENT/SETTING`), and in a control experiment
  (`dpa_sweep.choose: false`), none is chosen: the question there is the difference itself;
* a setting that followed a detector's labels also answers whether its returns to a known
  body got their label back in at least `RELABEL_GOAL` of the cases.

`Answers.summary` is what the report's "In short" repeats of each experiment: the choice with
the chosen setting's whole answer, costs included, so that a choice is never read without them.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import dpa_analysis.formatting as fmt
from dpa_analysis.formatting import count
from dpa_analysis.over_runs import BETTER, NO_DIFFERENCE, WORSE
from dpa_analysis.result_records import (
    KINDS,
    ExperimentResult,
    LabelSummary,
    Metric,
    MetricKind,
    SettingResult,
)

ASKED_SEEDS = 3  # the fewest seeds a setting should have for an answer that is not provisional
RELABEL_GOAL = 0.95  # the share of returns to a known body that must get that body's label back

FORGETTING = "forgetting_per_task"  # named by the task alone: "less: vanilla -1386 [...]"
COSTS = ("final", "forward_transfer")
FLIPS = ("final_flip_share", "train_flip_share")
PROVISIONAL = f"a side has fewer than the {ASKED_SEEDS} seeds an answer asks for"


def _said(title: str, kind: MetricKind, metric: Metric) -> tuple[str, str]:
    return metric.verdict, f"{title} {fmt.estimate(metric.vs_baseline, kind.digits, sign=True)}"


def _per_task(entry: SettingResult, key: str, title: str | None = None) -> list[tuple[str, str]]:
    """(verdict, 'title task difference [CI]') of a per-task metric, for every task compared;
    `title`: the metric's own unless given."""
    kind = KINDS[key]
    title = kind.title if title is None else title
    return [
        _said(f"{title} {task}".strip(), kind, m)
        for task, m in entry.per_task.get(key, {}).items()
        if m.vs_baseline is not None and m.vs_baseline.ci_low is not None
    ]


def _setting_metric(entry: SettingResult, key: str) -> list[tuple[str, str]]:
    m = entry.overall[key]
    if m.vs_baseline is None or m.vs_baseline.ci_low is None:
        return []
    return [_said(KINDS[key].title, KINDS[key], m)]


def _sentence(findings: list[tuple[str, str]], effect: dict[str, str], none: str) -> str:
    """The findings grouped by verdict: 'less: a, b; more: c; no difference: d'."""
    parts = []
    for verdict, word in effect.items():
        named = [text for v, text in findings if v == verdict]
        if named:
            parts.append(f"{word}: {', '.join(named)}")
    return "; ".join(parts) if parts else none


def _seeds(entry: SettingResult, base_seeds: list[int]) -> tuple[str, bool]:
    """'3 seeds against 4' and whether both sides have the seeds an answer asks for."""
    n, m = len(entry.seeds), len(base_seeds)
    return f"{count(n, 'seed')} against {m}", min(n, m) >= ASKED_SEEDS


def _continual(name: str, entry: SettingResult, seeds: str) -> str | None:
    forgetting = _per_task(entry, FORGETTING, "")
    costs = [f for key in COSTS for f in _per_task(entry, key)]
    costs += _setting_metric(entry, "average_performance")
    if not forgetting and not costs:
        return None
    said = _sentence(forgetting, {BETTER: "less", WORSE: "more", NO_DIFFERENCE: "no difference"}, "n/a")
    # Every cost metric is higher-is-better: its verdict reads as it is.
    cost = _sentence(costs, {WORSE: "worse", BETTER: "better", NO_DIFFERENCE: "no difference"}, "n/a")
    return f"* **{name}** ({seeds}). Forgetting: {said}. Learning: {cost}."


def _single_task(name: str, entry: SettingResult, seeds: str) -> str | None:
    flips = [f for key in FLIPS for f in _setting_metric(entry, key)]
    returns = _per_task(entry, "final")
    if not flips and not returns:
        return None
    said = _sentence(flips, {BETTER: "fewer", WORSE: "more", NO_DIFFERENCE: "no difference"}, "n/a")
    ret = _sentence(returns, {BETTER: "higher", WORSE: "lower", NO_DIFFERENCE: "no difference"}, "n/a")
    return f"* **{name}** ({seeds}). Flips: {said}. Return: {ret}."


def _labels(name: str, labels: LabelSummary) -> str | None:
    if not labels.returns:
        return None
    share = labels.returns_relabelled / labels.returns
    met = "meets" if share >= RELABEL_GOAL else "misses"
    return (
        f"* **{name}**'s labels: {labels.returns_relabelled} of {labels.returns} returns to a known "
        f"body got that body's label back ({fmt.percent(share, 0)}): {met} the "
        f"{fmt.percent(RELABEL_GOAL, 0)} asked, over {count(len(labels.per_run), 'run')}."
    )


@dataclass
class Answers:
    """An experiment's answers against its baseline, by the rules above."""

    baseline: str
    per_setting: dict[str, list[str]] = field(default_factory=dict)  # its answer, its labels
    chosen: list[str] = field(default_factory=list)  # the settings the rule takes
    choice: str | None = None  # the rule's sentence; None against another experiment's setting
    provisional: bool = False

    def lines(self) -> list[str]:
        """The experiment section's Markdown."""
        lines = [f"Answers (by the rules of `dpa_analysis.answers`), against {self.baseline}:", ""]
        lines += [line for said in self.per_setting.values() for line in said]
        if self.choice:
            lines.append(f"* Which setting (of those compared): {self.choice}")
        if self.provisional:
            lines.append(f"* Provisional: {PROVISIONAL}.")
        return lines

    def summary(self) -> list[str]:
        """The choice and the chosen setting's answer; every answer where there is no choice
        (against another experiment's setting, or no setting answered yet)."""
        head = f"against {self.baseline}: {self.choice}" if self.choice else f"against {self.baseline}:"
        if self.provisional:
            head += f" Provisional: {PROVISIONAL}."
        if self.choice is None:
            shown = [line for said in self.per_setting.values() for line in said]
        else:
            shown = [line for name in self.chosen for line in self.per_setting[name]]
        return [head, *shown]


def _choice(result: ExperimentResult, compared: list[tuple[str, SettingResult]]) -> tuple[list[str], str]:
    """(the settings taken, the sentence that says so)."""
    if result.protocol.switches:
        scored = []
        for name, entry in compared:
            forgetting = entry.per_task.get(FORGETTING, {}).values()
            less = sum(m.verdict == BETTER for m in forgetting)
            reduction = -sum(m.vs_baseline.mean for m in forgetting if m.vs_baseline is not None)
            if less and entry.overall["average_performance"].verdict != WORSE:
                scored.append((less, reduction, name))
        if not scored:
            return [], f"no setting forgets less than {result.baseline} without a worse average performance."
        less, _, best = max(scored)
        return [best], (
            f"{best}, which forgets less on {less} of {len(result.protocol.tasks)} tasks without "
            "a worse average performance."
        )
    chosen = [
        name
        for name, entry in compared
        if entry.overall["final_flip_share"].verdict == BETTER
        and all(m.verdict != WORSE for m in entry.per_task.get("final", {}).values())
    ]
    if not chosen:
        return (
            [],
            f"no setting flips less than {result.baseline} in evaluation at a return that is not lower.",
        )
    return chosen, f"{', '.join(chosen)}: fewer flips in evaluation at a return that is not lower."


def answers(result: ExperimentResult, choose: bool = True) -> Answers | None:
    """The experiment's answers; None without a baseline run or another setting to compare.
    `choose`: whether the rules take a setting (False for a control experiment)."""
    others = {name: e for name, e in result.settings.items() if name != result.baseline}
    if result.baseline_seeds is None or not others:
        return None
    answer = _continual if result.protocol.switches else _single_task
    found = Answers(result.baseline)
    compared = []
    for name, entry in others.items():
        seeds, enough = _seeds(entry, result.baseline_seeds)
        said = answer(name, entry, seeds)
        if said is None:
            found.per_setting[name] = [f"* **{name}** ({seeds}): too few seeds to answer."]
        else:
            compared.append((name, entry))
            found.provisional |= not enough
            found.per_setting[name] = [said]
        if entry.labels is not None and (labels := _labels(name, entry.labels)):
            found.per_setting[name].append(labels)  # a count over all its runs: it needs no second seed
    # Against another experiment's setting (E's detector against A's oracle) the question is
    # what the difference costs, not which setting to take; so in a control (A1: no switch).
    if compared and choose and "/" not in result.baseline:
        found.chosen, found.choice = _choice(result, compared)
    return found
