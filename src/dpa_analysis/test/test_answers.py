"""The report's answers follow their rules: effects only where the CI excludes 0, a choice by
the stated criterion, provisional under three seeds."""

from dpa_analysis.answers import answers


def diff(mean, low, high, verdict):
    return {"vs_baseline": {"mean": mean, "ci_low": low, "ci_high": high}, "verdict": verdict}


def setting(seeds, forgetting=None, final=None, average=None, flips=None, labels=None):
    entry = {"seeds": seeds, "metrics": {"forgetting_per_task": forgetting or {}, "final": final or {}}}
    if average:
        entry["average_performance_vs_baseline"], entry["average_performance_verdict"] = average
    if flips:
        entry["final_flip_share_vs_baseline"], entry["final_flip_share_verdict"] = flips
    if labels:
        entry["labels"] = labels
    return entry


BETTER = diff(-900, -1200, -600, "better")
SAME = diff(-50, -300, 200, "no difference")
LOWER = diff(-800, -1000, -600, "worse")


def continual(settings):
    return {
        "protocol": {"switch_every": 1000, "tasks": ["a", "b"]},
        "baseline": "lam-0",
        "settings": settings,
    }


def test_a_setting_that_forgets_less_at_no_cost_is_chosen_over_one_with_a_worse_average():
    result = continual(
        {
            "lam-0": setting([1, 2, 3]),
            "kl": setting(
                [1, 2, 3],
                forgetting={"a": BETTER, "b": SAME},
                final={"a": SAME},
                average=({"mean": 10, "ci_low": -5, "ci_high": 30}, "no difference"),
            ),
            "lam-1": setting(
                [1, 2, 3],
                forgetting={"a": BETTER, "b": BETTER},
                final={"a": LOWER},
                average=({"mean": -700, "ci_low": -900, "ci_high": -500}, "worse"),
            ),
            "lam-10": setting([1], forgetting={"a": {"vs_baseline": None, "verdict": "too few seeds"}}),
        }
    )
    lines = answers(result, [1, 2, 3]).lines()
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
    result = continual({"lam-0": setting([1, 2]), "kl": setting([1, 2], forgetting={"a": SAME, "b": SAME})})
    lines = answers(result, [1, 2]).lines()
    assert "no setting forgets less than lam-0" in lines[-2]
    assert lines[-1] == "* Provisional: a side has fewer than the 3 seeds an answer asks for."
    assert answers(result, None) is None  # no baseline run: nothing to answer
    result["baseline"] = "A/lam-0"  # another experiment's: nothing to choose between
    assert not any("Which setting" in line for line in answers(result, [1, 2]).lines())


def test_flip_counter_measures_and_a_detectors_labels():
    fewer = ({"mean": -0.5, "ci_low": -0.7, "ci_high": -0.3}, "better")
    result = {
        "protocol": {"switch_every": 0, "tasks": ["a"]},
        "baseline": "none",
        "settings": {
            "none": setting([1, 2, 3]),
            "terminate": setting([1, 2, 3], final={"a": diff(3000, 2000, 4000, "better")}, flips=fewer),
            "penalty": setting([1, 2, 3], final={"a": LOWER}, flips=fewer),
            "labelled": setting(
                [1, 2, 3],
                final={"a": SAME},
                labels={"returns": 20, "returns_relabelled": 18, "per_run": [{}, {}, {}]},
            ),
        },
    }
    text = "\n".join(answers(result, [1, 2, 3]).lines())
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
    result = {
        "protocol": {"switch_every": 0, "tasks": ["a"]},
        "baseline": "none",
        "settings": {
            "none": setting([1, 2, 3]),
            "terminate": setting([1, 2, 3], final={"a": diff(3000, 2000, 4000, "better")}),
        },
    }
    assert answers(result, [1, 2, 3]).lines()[-1] == (
        "* Which setting (of those compared): no setting flips less than none in evaluation at a "
        "return that is not lower."
    )


def test_the_summary_shows_every_chosen_setting_with_its_costs_and_only_those():
    fewer = ({"mean": -0.5, "ci_low": -0.7, "ci_high": -0.3}, "better")
    result = {
        "protocol": {"switch_every": 0, "tasks": ["a"]},
        "baseline": "none",
        "settings": {
            "none": setting([1, 2]),
            "terminate": setting([1, 2], final={"a": SAME}, flips=fewer),
            "low-std": setting([1, 2], final={"a": diff(3000, 2000, 4000, "better")}, flips=fewer),
            "penalty": setting([1, 2], final={"a": LOWER}, flips=fewer),  # flips less, at a cost
        },
    }
    head, *shown = answers(result, [1, 2]).summary()
    assert head == (
        "against none: terminate, low-std: fewer flips in evaluation at a return that is not lower. "
        "Provisional: a side has fewer than the 3 seeds an answer asks for."
    )
    assert [line.split(")")[0] for line in shown] == [
        "* **terminate** (2 seeds against 2",
        "* **low-std** (2 seeds against 2",
    ]
    assert "Return: no difference: final return a -50 [-300, +200]." in shown[0]

    continual_result = continual(
        {"lam-0": setting([1, 2, 3]), "kl": setting([1, 2, 3], forgetting={"a": BETTER}, final={"a": LOWER})}
    )
    head, *shown = answers(continual_result, [1, 2, 3]).summary()
    assert (
        head.startswith("against lam-0: kl, which forgets less on 1 of 2 tasks") and "Provisional" not in head
    )
    assert shown == [
        "* **kl** (3 seeds against 3). Forgetting: less: a -900 [-1200, -600]. "
        "Learning: worse: final return a -800 [-1000, -600]."
    ]
    assert answers(continual_result, None) is None


def test_a_control_experiment_chooses_nothing_and_its_summary_shows_every_answer():
    # A1's question is the difference itself (does pc end higher with no switch?), not flips
    result = {
        "protocol": {"switch_every": 0, "tasks": ["a"]},
        "baseline": "lam-0",
        "settings": {"lam-0": setting([1, 2, 3]), "pc": setting([1, 2, 3], final={"a": LOWER})},
    }
    chosen = answers(result, [1, 2, 3])
    assert chosen.choice.startswith("no setting flips less than lam-0")
    assert chosen.summary() == [chosen.summary()[0]]  # the flip rule took nothing, so nothing shown
    control = answers(result, [1, 2, 3], choose=False)
    assert control.choice is None and control.chosen == []
    assert not any("Which setting" in line for line in control.lines())
    assert control.summary() == [
        "against lam-0:",
        "* **pc** (3 seeds against 3). Flips: n/a. Return: lower: final return a -800 [-1000, -600].",
    ]
