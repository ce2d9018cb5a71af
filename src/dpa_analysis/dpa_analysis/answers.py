"""Each experiment's questions, answered in words from its comparisons with the baseline.

The rules are fixed here, not chosen per result:

* an effect is claimed only where the verdict of `results.verdict` says so: the 95 % CI of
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

ASKED_SEEDS = 3  # the fewest seeds a setting should have for an answer that is not provisional
RELABEL_GOAL = 0.95  # the share of returns to a known body that must get that body's label back

FORGETTING = ("forgetting_per_task", "")  # named by the task alone: "less: vanilla -1386 [...]"
COSTS = (("final", "final return"), ("forward_transfer", "forward transfer"))
FLIPS = (("final_flip_share", "evaluated flip share"), ("train_flip_share", "training flip share"))
PROVISIONAL = f"a side has fewer than the {ASKED_SEEDS} seeds an answer asks for"


def plural(n: int, noun: str) -> str:
    return noun if n == 1 else f"{noun}s"


def count(n: int, noun: str) -> str:
    """'1 seed', '3 seeds'."""
    return f"{n} {plural(n, noun)}"


def _fmt(e: dict, digits: int) -> str:
    return f"{e['mean']:+.{digits}f} [{e['ci_low']:+.{digits}f}, {e['ci_high']:+.{digits}f}]"


def _per_task(entry: dict, key: str, title: str, digits: int = 0) -> list[tuple[str, str]]:
    """(verdict, 'title task difference [CI]') of a per-task metric, for every task compared."""
    out = []
    for task, item in entry["metrics"].get(key, {}).items():
        if item.get("vs_baseline") is not None and item["vs_baseline"]["ci_low"] is not None:
            out.append((item["verdict"], f"{title} {task}".strip() + f" {_fmt(item['vs_baseline'], digits)}"))
    return out


def _setting_metric(entry: dict, key: str, title: str, digits: int) -> list[tuple[str, str]]:
    diff = entry.get(f"{key}_vs_baseline")
    if diff is None or diff["ci_low"] is None:
        return []
    return [(entry[f"{key}_verdict"], f"{title} {_fmt(diff, digits)}")]


def _sentence(findings: list[tuple[str, str]], effect: dict[str, str], none: str) -> str:
    """The findings grouped by verdict: 'less: a, b; more: c; no difference: d'."""
    parts = []
    for verdict, word in effect.items():
        named = [text for v, text in findings if v == verdict]
        if named:
            parts.append(f"{word}: {', '.join(named)}")
    return "; ".join(parts) if parts else none


def _seeds(entry: dict, base_seeds: list[int]) -> tuple[str, bool]:
    """'3 seeds against 4' and whether both sides have the seeds an answer asks for."""
    n, m = len(entry["seeds"]), len(base_seeds)
    return f"{count(n, 'seed')} against {m}", min(n, m) >= ASKED_SEEDS


def _continual(name: str, entry: dict, seeds: str) -> str | None:
    forgetting = _per_task(entry, *FORGETTING)
    costs = [
        f for key, title in COSTS for f in _per_task(entry, key, title, 2 if key == "forward_transfer" else 0)
    ]
    costs += _setting_metric(entry, "average_performance", "average performance", 0)
    if not forgetting and not costs:
        return None
    said = _sentence(forgetting, {"better": "less", "worse": "more", "no difference": "no difference"}, "n/a")
    # Every cost metric is higher-is-better: its verdict reads as it is.
    cost = _sentence(costs, {"worse": "worse", "better": "better", "no difference": "no difference"}, "n/a")
    return f"* **{name}** ({seeds}). Forgetting: {said}. Learning: {cost}."


def _single_task(name: str, entry: dict, seeds: str) -> str | None:
    flips = [f for key, title in FLIPS for f in _setting_metric(entry, key, title, 3)]
    returns = _per_task(entry, "final", "final return")
    if not flips and not returns:
        return None
    said = _sentence(flips, {"better": "fewer", "worse": "more", "no difference": "no difference"}, "n/a")
    ret = _sentence(returns, {"better": "higher", "worse": "lower", "no difference": "no difference"}, "n/a")
    return f"* **{name}** ({seeds}). Flips: {said}. Return: {ret}."


def _labels(name: str, labels: dict) -> str | None:
    if not labels["returns"]:
        return None
    share = labels["returns_relabelled"] / labels["returns"]
    met = "meets" if share >= RELABEL_GOAL else "misses"
    return (
        f"* **{name}**'s labels: {labels['returns_relabelled']} of {labels['returns']} returns to a known "
        f"body got that body's label back ({share:.0%}): {met} the {RELABEL_GOAL:.0%} asked, over "
        f"{count(len(labels['per_run']), 'run')}."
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


def _choice(result: dict, compared: list[tuple[str, dict]]) -> tuple[list[str], str]:
    """(the settings taken, the sentence that says so)."""
    if result["protocol"]["switch_every"]:
        scored = []
        for name, entry in compared:
            forgetting = entry["metrics"].get(FORGETTING[0], {}).values()
            less = sum(item.get("verdict") == "better" for item in forgetting)
            reduction = -sum(item["vs_baseline"]["mean"] for item in forgetting if item.get("vs_baseline"))
            if less and entry.get("average_performance_verdict") != "worse":
                scored.append((less, reduction, name))
        if not scored:
            return [], (
                f"no setting forgets less than {result['baseline']} without a worse average performance."
            )
        less, _, best = max(scored)
        return [best], (
            f"{best}, which forgets less on {less} of {len(result['protocol']['tasks'])} tasks without "
            "a worse average performance."
        )
    chosen = [
        name
        for name, entry in compared
        if entry.get("final_flip_share_verdict") == "better"
        and all(item.get("verdict") != "worse" for item in entry["metrics"].get("final", {}).values())
    ]
    if not chosen:
        return [], (
            f"no setting flips less than {result['baseline']} in evaluation at a return that is not lower."
        )
    return chosen, f"{', '.join(chosen)}: fewer flips in evaluation at a return that is not lower."


def answers(result: dict, base_seeds: list[int] | None, choose: bool = True) -> Answers | None:
    """The experiment's answers; None without a baseline run or another setting to compare.
    `choose`: whether the rules take a setting (False for a control experiment)."""
    others = {name: e for name, e in result["settings"].items() if name != result["baseline"]}
    if base_seeds is None or not others:
        return None
    answer = _continual if result["protocol"]["switch_every"] else _single_task
    found = Answers(result["baseline"])
    compared = []
    for name, entry in others.items():
        seeds, enough = _seeds(entry, base_seeds)
        said = answer(name, entry, seeds)
        if said is None:
            found.per_setting[name] = [f"* **{name}** ({seeds}): too few seeds to answer."]
        else:
            compared.append((name, entry))
            found.provisional |= not enough
            found.per_setting[name] = [said]
        if "labels" in entry and (labels := _labels(name, entry["labels"])):
            found.per_setting[name].append(labels)  # a count over all its runs: it needs no second seed
    # Against another experiment's setting (E's detector against A's oracle) the question is
    # what the difference costs, not which setting to take; so in a control (A1: no switch).
    if compared and choose and "/" not in result["baseline"]:
        found.chosen, found.choice = _choice(result, compared)
    return found
