"""The report's answers follow their rules: effects only where the CI excludes 0, a choice by
the stated criterion, provisional under three seeds."""

from dpa_analysis.answers import answers
from dpa_analysis.detection_scoring import LabelScore
from dpa_analysis.over_runs import Estimate
from dpa_analysis.result_records import (
    ExperimentResult,
    LabelSummary,
    Metric,
    Protocol,
    SettingResult,
)


def diff(mean, low, high, verdict):
    """A metric compared with the baseline: its difference [CI] and verdict."""
    return Metric(None, Estimate(3, mean, low, high), verdict)


def setting(seeds, forgetting=None, final=None, average=None, flips=None, labels=None):
    return SettingResult(
        seeds=seeds,
        anchor={},
        warm_starts=[0] * len(seeds),
        per_task={"forgetting_per_task": forgetting or {}, "final": final or {}},
        overall={
            "average_performance": average or Metric(None),
            "train_flip_share": Metric(None),
            "final_flip_share": flips or Metric(None),
        },
        task_means={},
        curves={},
        labels=labels,
    )


def labels(returns, relabelled, runs):
    """What answers read of a setting's label scores: the returns, and how many runs."""
    per_run = [(seed, LabelScore(0, [], 0, 0, 0, 0, 0)) for seed in range(1, runs + 1)]
    return LabelSummary(0, 0, returns, relabelled, 0, 0, 0, None, None, per_run)


def experiment(settings, base_seeds, baseline, tasks, switch_every):
    protocol = Protocol(tasks, tasks[0], switch_every, 3000, 1, 100, 3 if switch_every else 1)
    return ExperimentResult(
        folder="",
        protocol=protocol,
        commits=[],
        machines={},
        runs_without_machine=0,
        rechecks={},
        float_kernels={},
        wall_hours=0.0,
        references={},
        settings=settings,
        baseline=baseline,
        baseline_seeds=base_seeds,
    )


def continual(settings, base_seeds):
    return experiment(settings, base_seeds, "lam-0", ["a", "b"], 1000)


def single_task(settings, base_seeds, baseline="none"):
    return experiment(settings, base_seeds, baseline, ["a"], 0)


BETTER = diff(-900, -1200, -600, "better")
SAME = diff(-50, -300, 200, "no difference")
LOWER = diff(-800, -1000, -600, "worse")


def test_a_setting_that_forgets_less_at_no_cost_is_chosen_over_one_with_a_worse_average():
    result = continual(
        {
            "lam-0": setting([1, 2, 3]),
            "kl": setting(
                [1, 2, 3],
                forgetting={"a": BETTER, "b": SAME},
                final={"a": SAME},
                average=diff(10, -5, 30, "no difference"),
            ),
            "lam-1": setting(
                [1, 2, 3],
                forgetting={"a": BETTER, "b": BETTER},
                final={"a": LOWER},
                average=diff(-700, -900, -500, "worse"),
            ),
            "lam-10": setting([1], forgetting={"a": Metric(None, None, "too few seeds")}),
        },
        [1, 2, 3],
    )
    lines = answers(result).lines()
    text = "\n".join(lines)
    assert lines[0].startswith("Answers") and "against lam-0" in lines[0]
    assert "**kl** (3 seeds against 3). Forgetting: less: a -900 [-1200, -600]; no difference: b -50" in text
    assert "**lam-1** (3 seeds against 3). Forgetting: less: a -900" in text
    assert "Learning: worse: final return a -800 [-1000, -600], average performance -700" in text
    assert "**lam-10** (1 seed against 3): too few seeds to answer." in text
    # lam-1 forgets less on more tasks, but its average performance is worse: kl is the choice
    assert lines[-1] == (
        "* Which setting (of those compared): kl, which forgets less on 1 of 2 tasks without a worse "
        "average performance."
    )


def test_no_reduction_says_none_and_two_seeds_are_provisional():
    settings = {"lam-0": setting([1, 2]), "kl": setting([1, 2], forgetting={"a": SAME, "b": SAME})}
    result = continual(settings, [1, 2])
    lines = answers(result).lines()
    assert "no setting forgets less than lam-0" in lines[-2]
    assert lines[-1] == "* Provisional: a side has fewer than the 3 seeds an answer asks for."
    assert answers(continual(settings, None)) is None  # no baseline run: nothing to answer
    result.baseline = "A/lam-0"  # another experiment's: nothing to choose between
    assert not any("Which setting" in line for line in answers(result).lines())


def test_flip_counter_measures_and_a_detectors_labels():
    fewer = diff(-0.5, -0.7, -0.3, "better")
    result = single_task(
        {
            "none": setting([1, 2, 3]),
            "terminate": setting([1, 2, 3], final={"a": diff(3000, 2000, 4000, "better")}, flips=fewer),
            "penalty": setting([1, 2, 3], final={"a": LOWER}, flips=fewer),
            "labelled": setting([1, 2, 3], final={"a": SAME}, labels=labels(20, 18, runs=3)),
        },
        [1, 2, 3],
    )
    text = "\n".join(answers(result).lines())
    assert (
        "**terminate** (3 seeds against 3). Flips: fewer: evaluated flip share -0.500 [-0.700, -0.300]."
        in text
    )
    assert "Return: higher: final return a +3000 [+2000, +4000]." in text
    assert (
        "**labelled**'s labels: 18 of 20 returns" in text
        and "(90%): misses the 95% asked, over 3 runs" in text
    )
    # penalty flips less too, but at a lower return
    assert text.endswith(
        "* Which setting (of those compared): terminate: fewer flips in evaluation at a return that is "
        "not lower."
    )


def test_no_counter_measure_chosen_when_evaluated_flips_do_not_differ():
    # D's baseline is itself named "none": the sentence must not read "none flips less than none"
    result = single_task(
        {
            "none": setting([1, 2, 3]),
            "terminate": setting([1, 2, 3], final={"a": diff(3000, 2000, 4000, "better")}),
        },
        [1, 2, 3],
    )
    assert answers(result).lines()[-1] == (
        "* Which setting (of those compared): no setting flips less than none in evaluation at a "
        "return that is not lower."
    )


def test_the_summary_shows_every_chosen_setting_with_its_costs_and_only_those():
    fewer = diff(-0.5, -0.7, -0.3, "better")
    result = single_task(
        {
            "none": setting([1, 2]),
            "terminate": setting([1, 2], final={"a": SAME}, flips=fewer),
            "low-std": setting([1, 2], final={"a": diff(3000, 2000, 4000, "better")}, flips=fewer),
            "penalty": setting([1, 2], final={"a": LOWER}, flips=fewer),  # flips less, at a cost
        },
        [1, 2],
    )
    head, *shown = answers(result).summary()
    assert head == (
        "against none: terminate, low-std: fewer flips in evaluation at a return that is not lower. "
        "Provisional: a side has fewer than the 3 seeds an answer asks for."
    )
    assert [line.split(")")[0] for line in shown] == [
        "* **terminate** (2 seeds against 2",
        "* **low-std** (2 seeds against 2",
    ]
    assert "Return: no difference: final return a -50 [-300, +200]." in shown[0]

    settings = {
        "lam-0": setting([1, 2, 3]),
        "kl": setting([1, 2, 3], forgetting={"a": BETTER}, final={"a": LOWER}),
    }
    head, *shown = answers(continual(settings, [1, 2, 3])).summary()
    assert (
        head.startswith("against lam-0: kl, which forgets less on 1 of 2 tasks") and "Provisional" not in head
    )
    assert shown == [
        "* **kl** (3 seeds against 3). Forgetting: less: a -900 [-1200, -600]. "
        "Learning: worse: final return a -800 [-1000, -600]."
    ]
    assert answers(continual(settings, None)) is None


def test_a_control_experiment_chooses_nothing_and_its_summary_shows_every_answer():
    # A1's question is the difference itself (does pc end higher with no switch?), not flips
    result = single_task(
        {"lam-0": setting([1, 2, 3]), "pc": setting([1, 2, 3], final={"a": LOWER})}, [1, 2, 3], "lam-0"
    )
    chosen = answers(result)
    assert chosen.choice.startswith("no setting flips less than lam-0")
    assert chosen.summary() == [chosen.summary()[0]]  # the flip rule took nothing, so nothing shown
    control = answers(result, choose=False)
    assert control.choice is None and control.chosen == []
    assert not any("Which setting" in line for line in control.lines())
    assert control.summary() == [
        "against lam-0:",
        "* **pc** (3 seeds against 3). Flips: n/a. Return: lower: final return a -800 [-1000, -600].",
    ]
