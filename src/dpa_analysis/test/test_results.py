"""The results report from sweep folders: run folders written in their real formats with
evaluations whose forgetting is known, read back by `dpa_analysis.results`."""

import dataclasses
import json

import numpy as np
import pytest
import yaml

from dpa_analysis.detection_scoring import score_labels
from dpa_analysis.over_runs import difference, verdict
from dpa_analysis.result_records import ExperimentResult, RecheckCells
from dpa_analysis.results import (
    ExperimentSpec,
    NotAnExperiment,
    blocks_of,
    compare_settings,
    experiment_results,
    write_results,
)
from dpa_analysis.run_archive import TRAINING_FILE, ArchiveError, archive_sweep, portable_trial_file
from dpa_msgs_py import contract
from dpa_msgs_py.record_log import MetricsLog, RecordLogError, append_record
from dpa_msgs_py.records import EvalResult, PPOStats, Recheck, TaskChange, UpdateStats
from dpa_runtime.state_file import StateFileError

CONFIG = {
    contract.SIM_NODE.name: {
        "tasks": ["vanilla", "bigleg"],
        "initial_task": "vanilla",
        "switch_every": 100,
        "num_envs": 4,
    },
    contract.LEARNER_NODE.name: {
        "total_env_steps": 300,
        "eval_every": 50,
        "anchor.lam": 0.0,
        "anchor.schedule": "constant",
    },
}


def forgetting_points(drop: float) -> dict[int, tuple[float, ...]]:
    """Three blocks (vanilla, bigleg, vanilla); vanilla learned to 1000 and bigleg to 500 in
    their first blocks; while bigleg trains, vanilla falls by `drop`."""
    return {  # env-step: (vanilla, bigleg)
        50: (500.0, 100.0),
        100: (1000.0, 200.0),
        150: (1000.0 - drop / 2, 400.0),
        200: (1000.0 - drop, 500.0),
        250: (1000.0, 450.0),
        300: (1100.0, 450.0),
    }


def write_run(
    folder,
    drop: float = 0.0,
    state="finished",
    flip_rate=0.1,
    config=CONFIG,
    eval_flips=0.0,
    warm=False,
    machines=None,
    points=None,
):
    """A run folder evaluated at `points` (env-step: a return per task of the config, in its
    order; default: `forgetting_points(drop)`)."""
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps(config))
    status = {"state": state, "commit": "abc", "wall_s": 3600.0}
    if machines is not None:  # run.json before it recorded machines has none
        status["machines"] = machines
    (folder / contract.RUN_FILE).write_text(json.dumps(status))
    metrics = MetricsLog(folder / contract.METRICS_FILE)
    for update in (1, 2):
        skipped = vars(PPOStats.skipped())
        metrics.write(
            UpdateStats(
                **skipped,
                update=update,
                env_steps=100 * update,
                flip_rate=flip_rate,
                warm_started=warm and update == 2,
            )
        )
    metrics.close()
    points = forgetting_points(drop) if points is None else points
    blocks = blocks_of(config)
    log = MetricsLog(folder / contract.EVAL_FILE)
    for k, (t, returns) in enumerate(points.items()):
        trained = [task for task, start in blocks if start < t or start == 0][-1]
        for task, r in zip(config[contract.SIM_NODE.name]["tasks"], returns):
            log.write(EvalResult(k, t, k, trained, task, True, 5, r, 1.0, r - 1, r + 1, r, eval_flips))
    log.close()


def test_forgetting_and_its_difference_to_plain_ppo_come_out_as_written(tmp_path):
    for seed, (plain, anchored) in enumerate([(300.0, 10.0), (320.0, 0.0), (280.0, 20.0)], 1):
        write_run(tmp_path / "lam-0" / f"seed-{seed}", plain)
        write_run(tmp_path / "lam-1" / f"seed-{seed}", anchored, flip_rate=0.2)
        write_run(tmp_path / "lam-9" / f"seed-{seed}", plain)  # the same as plain PPO
    write_run(tmp_path / "lam-1" / "seed-4", 999.0, state="running")  # unfinished: not counted

    result = experiment_results(tmp_path)
    assert list(result.settings) == ["lam-0", "lam-1", "lam-9"]  # plain PPO first
    compare_settings(result, "lam-0", result.settings["lam-0"])
    assert result.protocol.blocks == 3 and result.wall_hours == pytest.approx(9.0)
    plain, anchored = result.settings["lam-0"], result.settings["lam-1"]
    assert anchored.seeds == [1, 2, 3]
    forgetting = anchored.per_task["forgetting_per_task"]["vanilla"]
    assert forgetting.estimate.mean == pytest.approx(10.0)
    assert plain.per_task["forgetting_per_task"]["vanilla"].estimate.mean == pytest.approx(300.0)
    assert forgetting.vs_baseline.mean == pytest.approx(-290.0)
    assert forgetting.vs_baseline.ci_high < 0 and forgetting.verdict == "better"
    same = result.settings["lam-9"].per_task["forgetting_per_task"]["vanilla"]
    assert same.vs_baseline.mean == 0.0 and same.verdict == "no difference"
    worst = anchored.per_task["worst_retention_per_task"]["vanilla"].estimate.mean
    assert worst == pytest.approx(0.99)
    flips = anchored.overall["train_flip_share"]
    assert flips.estimate.mean == pytest.approx(0.2)
    assert flips.vs_baseline.mean == pytest.approx(0.1)
    assert flips.verdict == "worse"  # more flipping
    assert [t for t, _ in plain.curves["vanilla"]] == [50, 100, 150, 200, 250, 300]

    planned = {"lam-0": [1, 2, 3], "lam-1": [1, 2, 3, 4], "lam-5": [1]}  # the file's grid
    spec = ExperimentSpec("T", tmp_path, planned=planned)
    pictured = []  # the settings whose final policies the report is asked to draw
    readme = write_results(
        [spec], tmp_path / "report", "dpa report T=x", "", lambda *asked: pictured.append(asked) or []
    )
    assert pictured == [("T", tmp_path, ["lam-0", "lam-1"])]  # the baseline and the chosen, not lam-9
    text = readme.read_text()
    # lam-1's seed 4 is still running; lam-5 never ran; lam-9 is not in the grid
    assert (
        "* Not run, of the experiment file's grid (or not finished): lam-1 seed [4]; lam-5 seed [1]." in text
    )
    assert "## Experiment T" in text and "![evaluated returns](T_curves.png)" in text
    # "In short", above the sections: the choice with the chosen setting's whole answer
    short = text.split("## In short")[1].split("## Experiment T")[0]
    assert "* **T** (vanilla <-> bigleg), against lam-0: lam-1, which forgets less on 1 of 2 tasks" in short
    assert "\n  * **lam-1** (3 seeds against 3). Forgetting: less: vanilla -290 [" in short
    assert "**lam-9**" not in short  # not chosen: its answer is in its section only
    assert "forgetting vanilla -290 [" in text and "better" in text and "no difference" in text
    assert (tmp_path / "report" / "T_curves.png").stat().st_size > 10_000
    saved = json.loads((tmp_path / "report" / "results.json").read_text())
    assert saved["experiments"]["T"]["settings"]["lam-1"]["seeds"] == [1, 2, 3]
    forgetting = saved["experiments"]["T"]["settings"]["lam-1"]["metrics"]["forgetting_per_task"]["vanilla"]
    assert forgetting["vs_baseline"]["mean"] == pytest.approx(-290.0) and forgetting["verdict"] == "better"
    assert saved["experiments"]["T"]["settings"]["lam-1"]["train_flip_share_verdict"] == "worse"
    assert saved["experiments"]["T"]["not_run"] == {"lam-1": [4], "lam-5": [1]}
    complete = write_results([ExperimentSpec("T", tmp_path, planned={"lam-0": [1, 3]})], tmp_path / "r2", "x")
    assert "* Every run of the experiment file's grid (settings x seeds) is here." in complete.read_text()
    without = write_results([ExperimentSpec("T", tmp_path)], tmp_path / "r3", "x").read_text()
    assert "grid" not in without  # no experiment file, no grid to hold the runs against


THREE_TASKS = {  # experiment F's bodies in blocks of their own lengths, 500 env-steps: 6 blocks
    contract.SIM_NODE.name: {
        "tasks": ["vanilla", "bigleg", "bigfoot"],
        "initial_task": "vanilla",
        "switch_every": 0,
        "blocks": ["vanilla:100", "bigleg:50", "bigfoot:100"],
        "num_envs": 4,
    },
    contract.LEARNER_NODE.name: CONFIG[contract.LEARNER_NODE.name] | {"total_env_steps": 500},
}
# Env-step: (vanilla, bigleg, bigfoot). Block k owns the evaluations after its start up to the
# next block's start: 0 vanilla (0, 100], 1 bigleg (100, 150], 2 bigfoot (150, 250], 3 vanilla
# (250, 350], 4 bigleg (350, 400], 5 bigfoot (400, 500]. The rows at each block's end:
THREE_TASK_POINTS = {
    50: (500.0, 50.0, 40.0),
    100: (1000.0, 100.0, 80.0),  # end of 0
    150: (900.0, 600.0, 70.0),  # end of 1
    200: (800.0, 500.0, 300.0),
    250: (700.0, 400.0, 800.0),  # end of 2
    300: (1000.0, 350.0, 700.0),
    350: (1100.0, 300.0, 600.0),  # end of 3
    400: (1000.0, 650.0, 500.0),  # end of 4
    450: (950.0, 600.0, 850.0),
    500: (900.0, 550.0, 900.0),  # end of 5
}


def test_three_tasks_in_blocks_give_the_matrix_of_block_ends_and_each_task_s_forgetting(tmp_path):
    """Two seeds, the second 20 higher everywhere: the matrix is the mean (10 higher than the
    table), forgetting is the same in both."""
    for seed, offset in ((1, 0.0), (2, 20.0)):
        points = {t: tuple(r + offset for r in returns) for t, returns in THREE_TASK_POINTS.items()}
        write_run(tmp_path / "lam-0" / f"seed-{seed}", config=THREE_TASKS, points=points)
    result = experiment_results(tmp_path)
    assert result.protocol.blocks == 6 and result.protocol.shows_block_ends
    setting = result.settings["lam-0"]
    rows = [
        (row.block, row.trained, {t: e.mean for t, e in row.returns.items()}) for row in setting.block_ends
    ]
    assert rows == [
        (0, "vanilla", {"vanilla": 1010.0, "bigleg": 110.0, "bigfoot": 90.0}),
        (1, "bigleg", {"vanilla": 910.0, "bigleg": 610.0, "bigfoot": 80.0}),
        (2, "bigfoot", {"vanilla": 710.0, "bigleg": 410.0, "bigfoot": 810.0}),
        (3, "vanilla", {"vanilla": 1110.0, "bigleg": 310.0, "bigfoot": 610.0}),
        (4, "bigleg", {"vanilla": 1010.0, "bigleg": 660.0, "bigfoot": 510.0}),
        (5, "bigfoot", {"vanilla": 910.0, "bigleg": 560.0, "bigfoot": 910.0}),
    ]
    # vanilla: 1000 - 900 and 1000 - 700 (after block 0), 1100 - 1000 and 1100 - 900 (after 3)
    forgetting = {t: m.estimate.mean for t, m in setting.per_task["forgetting_per_task"].items()}
    assert forgetting == {"vanilla": 175.0, "bigleg": 200.0, "bigfoot": 250.0}

    text = write_results([ExperimentSpec("F", tmp_path)], tmp_path / "r", "x").read_text()
    assert (
        "* Protocol: blocks vanilla 100 -> bigleg 50 -> bigfoot 100 env-steps, then again from the "
        "first, 500 env-steps per run (6 blocks)" in text
    )
    table = text.split("**lam-0** (2 seeds):")[1]
    assert "| block | trained | vanilla | bigleg | bigfoot |\n|---|---|---|---|---|\n" in table
    assert "| 0 | vanilla | 1010 | 110 | 90 |\n| 1 | bigleg | 910 | 610 | 80 |\n" in table
    assert "| 5 | bigfoot | 910 | 560 | 910 |\n" in table
    saved = json.loads((tmp_path / "r" / "results.json").read_text())["experiments"]["F"]
    assert saved["protocol"]["explicit_blocks"] == ["vanilla:100", "bigleg:50", "bigfoot:100"]
    row = saved["settings"]["lam-0"]["block_ends"][2]
    assert (row["block"], row["trained"], row["returns"]["bigfoot"]["mean"]) == (2, "bigfoot", 810.0)
    assert row["returns"]["bigfoot"]["values"] == [800.0, 820.0]


def test_two_tasks_have_no_block_end_matrix_and_three_in_turn_start_at_the_initial_task(tmp_path):
    write_run(tmp_path / "lam-0" / "seed-1", 300.0)
    saved = json.loads(
        (
            write_results([ExperimentSpec("T", tmp_path)], tmp_path / "r", "x").parent / "results.json"
        ).read_text()
    )
    assert "block_ends" not in saved["experiments"]["T"]["settings"]["lam-0"]
    assert "explicit_blocks" not in saved["experiments"]["T"]["protocol"]
    sim = THREE_TASKS[contract.SIM_NODE.name] | {"blocks": [], "switch_every": 100, "initial_task": "bigleg"}
    assert blocks_of(THREE_TASKS | {contract.SIM_NODE.name: sim}) == [
        ("bigleg", 0),
        ("bigfoot", 100),
        ("vanilla", 200),
        ("bigleg", 300),
        ("bigfoot", 400),
    ]


def test_the_protocol_names_the_machines_the_runs_ran_on(tmp_path):
    epyc, xeon = "AMD EPYC; torch 2.13.0+cpu (AVX2)", "Intel Xeon; torch 2.13.0+cpu (AVX512)"
    write_run(tmp_path / "lam-0" / "seed-1", 300.0, machines=[epyc])
    write_run(tmp_path / "lam-0" / "seed-2", 300.0, machines=[xeon, epyc])  # resumed elsewhere
    write_run(tmp_path / "lam-1" / "seed-1", 10.0)  # older code: run.json without machines
    result = experiment_results(tmp_path)
    assert result.machines == {epyc: 2, xeon: 1} and result.runs_without_machine == 1
    text = write_results([ExperimentSpec("T", tmp_path)], tmp_path / "r", "x").read_text()
    assert (
        f"* Machines: {epyc} (2 runs); {xeon} (1 run); not recorded for 1 run (older code). "
        "A cell of native float kernels repeats its numbers on a machine of its own kind" in text
    )


def test_the_protocol_says_which_runs_ran_portable_float_kernels(tmp_path):
    epyc = "AMD EPYC; torch 2.13.0+cpu (DEFAULT, MKL compatible)"
    learner = CONFIG[contract.LEARNER_NODE.name] | {"float_kernels": "portable"}
    portable = CONFIG | {contract.LEARNER_NODE.name: learner}
    write_run(tmp_path / "lam-0" / "seed-1", 300.0, config=portable, machines=[epyc])
    write_run(tmp_path / "lam-0" / "seed-2", 300.0, config=portable, machines=[epyc])
    only_portable = write_results([ExperimentSpec("T", tmp_path)], tmp_path / "r", "x").read_text()
    assert "Every run ran `float_kernels: portable`" in only_portable
    assert "native float kernels" not in only_portable
    write_run(tmp_path / "lam-1" / "seed-1", 300.0, machines=[epyc])  # no float_kernels: native
    assert experiment_results(tmp_path).float_kernels == {"portable": 2, "native": 1}
    mixed = write_results([ExperimentSpec("T", tmp_path)], tmp_path / "r2", "x").read_text()
    assert "2 runs ran `float_kernels: portable`" in mixed and "A cell of native float kernels" in mixed


def test_the_protocol_counts_the_cells_dpa_recheck_reran_by_machine(tmp_path):
    epyc, xeon = "AMD EPYC; torch 2.13.0+cpu (AVX2)", "Intel Xeon; torch 2.13.0+cpu (AVX512)"
    for seed in (1, 2, 3):
        write_run(tmp_path / "lam-0" / f"seed-{seed}", 300.0)
    cell = {seed: tmp_path / "lam-0" / f"seed-{seed}" / contract.RECHECKS_FILE for seed in (1, 2, 3)}
    append_record(cell[1], Recheck(204800, 4, "", [epyc], "abc"))
    append_record(cell[2], Recheck(204800, 4, "evaluation 0 of vanilla ...", [epyc], "abc"))
    append_record(cell[2], Recheck(204800, 4, "", [xeon], "abc"))  # the same again, on another machine
    append_record(cell[3], Recheck(100, 0, "", [epyc], "abc"))  # stopped before an evaluation: not counted
    assert experiment_results(tmp_path).rechecks == {
        epyc: RecheckCells(same=["lam-0/seed-1"], different=["lam-0/seed-2"]),
        xeon: RecheckCells(same=["lam-0/seed-2"], different=[]),
    }
    text = write_results([ExperimentSpec("T", tmp_path)], tmp_path / "r", "x").read_text()
    assert (
        f"Rerun by `dpa recheck` on {epyc}: 1 of 2 cells gave their archived evaluations (not lam-0/seed-2). "
        f"Rerun by `dpa recheck` on {xeon}: 1 of 1 cells gave their archived evaluations." in text
    )


def test_a_difference_needs_two_seeds_a_side_and_an_empty_folder_is_no_experiment(tmp_path):
    assert verdict(difference([1.0], [2.0, 3.0]), True) == "too few seeds"
    assert verdict(difference([1.0, 1.1, 0.9], [5.0, 5.1, 4.9]), True) == "better"
    assert verdict(difference([1.0, 1.1, 0.9], [5.0, 5.1, 4.9]), False) == "worse"
    with pytest.raises(NotAnExperiment, match="no finished run"):
        experiment_results(tmp_path)


@pytest.mark.parametrize("n_base, n_other", [(5, 5), (5, 3), (3, 3)])
def test_a_verdict_claims_an_effect_between_seeds_of_one_distribution_as_rarely_as_95_percent_allows(
    n_base, n_other
):
    # The report's seed counts. A percentile bootstrap of the difference claimed an effect in
    # 13-20 % of these null comparisons; a 95 % interval may do so in about 5 %.
    rng = np.random.default_rng(7)
    null = [difference(rng.normal(size=n_base), rng.normal(size=n_other)) for _ in range(400)]
    assert sum(verdict(d, True) != "no difference" for d in null) / 400 <= 0.08
    # and a real difference of 4 standard deviations is still found, nearly always
    shifted = [difference(rng.normal(size=n_base), rng.normal(4.0, size=n_other)) for _ in range(100)]
    assert sum(verdict(d, True) == "better" for d in shifted) >= 80


def test_a_difference_without_spread_on_either_side_is_exact():
    assert verdict(difference([0.0, 0.0, 0.0], [0.0, 0.0]), True) == "no difference"
    assert verdict(difference([1.0, 1.0], [2.0, 2.0, 2.0]), True) == "better"
    one_sided = difference([1.0, 1.0, 1.0], [2.0, 2.1, 1.9])  # Welch's interval from one side's spread
    assert one_sided.ci_low < 1.0 < one_sided.ci_high and verdict(one_sided, True) == "better"


def test_the_interval_of_a_difference_of_shares_stays_within_what_shares_can_differ_by():
    base, other = [0.0, 0.0, 0.9], [1.0, 0.1, 1.0]  # D-like: few seeds, far apart
    open_ended = difference(base, other)
    assert open_ended.ci_high > 1.0  # Welch's t knows no bounds
    shares = difference(base, other, share=True)
    assert (shares.mean, shares.ci_low, shares.ci_high) == (open_ended.mean, open_ended.ci_low, 1.0)
    narrow = difference([0.1, 0.12, 0.11], [0.3, 0.31, 0.29], share=True)
    assert narrow.ci_low == difference([0.1, 0.12, 0.11], [0.3, 0.31, 0.29]).ci_low  # inside: unchanged


def change(env_steps, to_task, from_task="?"):
    return TaskChange("dynamics", env_steps, env_steps // 4, from_task, to_task, 9.0, 5.0)


def test_labels_are_scored_against_the_bodies_the_sim_ran():
    blocks = [("vanilla", 0), ("bigleg", 100), ("vanilla", 200), ("longlegs", 300), ("bigleg", 400)]
    right = [change(110, "task_1"), change(205, "task_0"), change(330, "task_2"), change(420, "task_1")]
    score = score_labels(list(reversed(right)), blocks, "task_0")  # in any order
    assert (score.switches, score.delays, score.false_alarms) == (4, [10, 5, 30, 20], 0)
    assert (score.returns, score.returns_relabelled, score.new_bodies, score.new_bodies_new_label) == (
        2,
        2,
        2,
        2,
    )

    # vanilla's return relabelled as a new task, a false alarm in longlegs' block, and the
    # return to bigleg missed
    wrong = [change(110, "task_1"), change(205, "task_2"), change(330, "task_3"), change(350, "task_4")]
    score = score_labels(wrong, blocks, "task_0")
    assert (score.delays, score.false_alarms) == ([10, 5, 30], 1)
    assert (score.returns, score.returns_relabelled, score.new_bodies, score.new_bodies_new_label) == (
        2,
        0,
        2,
        2,
    )
    # a new body given a label already in use is not a new label
    score = score_labels(
        [change(110, "task_1"), change(205, "task_0"), change(330, "task_1")], blocks, "task_0"
    )
    assert (score.new_bodies, score.new_bodies_new_label) == (2, 1)


def test_a_baseline_of_another_experiment_and_the_labels_of_runs_that_followed_a_detector(tmp_path):
    """E against A's kl-0.2: the README compares across experiments and scores E's labels."""
    detector_config = {
        contract.SIM_NODE.name: CONFIG[contract.SIM_NODE.name],
        contract.LEARNER_NODE.name: {**CONFIG[contract.LEARNER_NODE.name], "task_source": "detector"},
    }
    for seed in (1, 2, 3):
        write_run(tmp_path / "A" / "kl-0.2" / f"seed-{seed}", 10.0 * seed)
        run = tmp_path / "E" / "kl-0.2" / f"seed-{seed}"
        write_run(run, 300.0 + 10 * seed, config=detector_config)
        back = "task_0" if seed != 3 else "task_2"  # seed 3 gave vanilla's return a new label
        for c in (change(104, "task_1", "task_0"), change(212, back, "task_1")):
            append_record(run / contract.TASK_CHANGES_FILE, c)
    specs = [
        ExperimentSpec("A", tmp_path / "A", baseline="kl-0.2"),
        ExperimentSpec("E", tmp_path / "E", baseline="A/kl-0.2"),
    ]
    pictured = []
    text = write_results(
        specs,
        tmp_path / "report",
        "dpa report A=x E=y",
        "",
        lambda n, _, shown: pictured.append((n, shown)) or [],
    ).read_text()
    assert pictured == [("A", ["kl-0.2"]), ("E", ["kl-0.2"])]  # E chooses nothing: its own settings
    e = json.loads((tmp_path / "report" / "results.json").read_text())["experiments"]["E"]
    assert e["baseline"] == "A/kl-0.2"
    forgetting = e["settings"]["kl-0.2"]["metrics"]["forgetting_per_task"]["vanilla"]
    assert forgetting["vs_baseline"]["mean"] == pytest.approx(300.0) and forgetting["verdict"] == "worse"
    labels = e["settings"]["kl-0.2"]["labels"]
    assert (labels["switches"], labels["detected"], labels["false_alarms"]) == (6, 6, 0)
    assert (labels["returns"], labels["returns_relabelled"], labels["delay_max"]) == (3, 2, 12)
    assert "2 of 3 returns to a known body given that body's label back (67%)" in text
    assert "followed the detector's labels (3 runs): 6 of 6 switches detected" in text
    assert "max 12), 0 false alarms;" in text
    assert "2 of 3 returns to a known body got that body's label back (67%): misses the 95% asked" in text
    assert "Against the baseline A/kl-0.2" in text
    # nothing is chosen against another experiment's setting: "In short" gives E's answers
    short = text.split("## In short")[1].split("## Experiment")[0]
    assert "* **E** (vanilla <-> bigleg), against A/kl-0.2:\n  * **kl-0.2** (3 seeds against 3)" in short
    assert "  * **kl-0.2**'s labels: 2 of 3 returns" in short
    assert "* **A**" not in short  # A has only its baseline: nothing answered
    assert "Only the baseline (kl-0.2) has finished runs" in text  # A itself: nothing to compare

    alone = write_results(specs[1:], tmp_path / "alone", "dpa report E=y").read_text()
    assert "Nothing compared: its baseline A/kl-0.2 is in experiment A, which this report leaves out" in alone


def test_a_single_task_experiment_is_compared_with_its_named_baseline(tmp_path):
    one_task = {
        contract.SIM_NODE.name: {**CONFIG[contract.SIM_NODE.name], "switch_every": 0},
        contract.LEARNER_NODE.name: CONFIG[contract.LEARNER_NODE.name],
    }
    for seed in (1, 2, 3):
        write_run(
            tmp_path / "none" / f"seed-{seed}",
            0.0,
            flip_rate=0.3 + 0.01 * seed,
            config=one_task,
            eval_flips=0.5,
        )
        write_run(
            tmp_path / "terminate" / f"seed-{seed}",
            0.0,
            flip_rate=0.01 * seed,
            config=one_task,
            warm=seed == 2,
        )
    text = write_results([ExperimentSpec("D", tmp_path, baseline="none")], tmp_path / "r", "x").read_text()
    assert "task vanilla only (no switch), 300 env-steps per run (1 block)" in text
    assert "Runs: none seeds [1, 2, 3], terminate seeds [1, 2, 3]" in text
    assert "Forward transfer: one task, no switch, so nothing to transfer to." in text
    assert (
        "forgetting" not in text.split("## Experiment D")[1].split("Against")[0]
    )  # no switch, no forgetting
    assert "Against the baseline none" in text
    assert "dropped by the warm start (per run, in the order of the seeds): terminate [0, 1, 0]." in text
    assert "training flip share -0.300 [" in text
    assert "evaluated flip share -0.500 [-0.500, -0.500]: better" in text
    answers = text.split("Answers (by the rules of `dpa_analysis.answers`), against none:")[1]
    assert "**terminate** (3 seeds against 3). Flips: fewer: evaluated flip share -0.500" in answers
    assert "* **D** (vanilla alone), against none: terminate: fewer flips" in text

    # The same runs as a control experiment: no setting is taken, every answer is shown
    write_run(tmp_path / "head-height" / "seed-1", 0.0, config=one_task)
    spec = ExperimentSpec("D", tmp_path, baseline="none", choose=False)
    pictured = []
    control = write_results(
        [spec], tmp_path / "r2", "x", "", lambda _, __, shown: pictured.append(shown) or []
    ).read_text()
    assert pictured == [["none", "head-height", "terminate"]]  # no choice by design: every setting
    assert "Which setting" not in control
    summary = control.split("## In short")[1].split("## Experiment D")[0]
    assert "* **D** (vanilla alone), against none:\n  * **head-height** (1 seed" in summary
    assert "\n  * **terminate** (3 seeds against 3). Flips: fewer" in summary


def write_reference(folder, at_50: float):
    """A single-task run of bigleg from scratch: its evaluations reach 500 at env-step 100."""
    config = {
        contract.SIM_NODE.name: {
            **CONFIG[contract.SIM_NODE.name],
            "initial_task": "bigleg",
            "switch_every": 0,
        },
        contract.LEARNER_NODE.name: {**CONFIG[contract.LEARNER_NODE.name], "total_env_steps": 100},
    }
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps(config))
    (folder / contract.RUN_FILE).write_text(
        json.dumps({"state": "finished", "commit": "abc", "wall_s": 60.0})
    )
    log = MetricsLog(folder / contract.EVAL_FILE)
    for k, (t, r) in enumerate(((50, at_50), (100, 500.0))):
        log.write(EvalResult(k, t, k, "bigleg", "bigleg", True, 5, r, 1.0, r - 1, r + 1, r, 0.0))
    log.close()


def test_forward_transfer_is_against_the_mean_curve_of_the_reference_runs(tmp_path):
    for seed in (1, 2):
        write_run(tmp_path / "lam-0" / f"seed-{seed}", 300.0)
    write_reference(tmp_path / "ref-bigleg" / "seed-1", 100.0)
    write_reference(tmp_path / "ref-bigleg" / "seed-2", 300.0)
    result = experiment_results(tmp_path)
    assert list(result.settings) == ["lam-0"] and result.references == {"ref-bigleg": [1, 2]}
    transfer = result.settings["lam-0"].per_task["forward_transfer"]
    # bigleg's first block (100-200] reaches 400 then 500 against the references' mean 200
    # then 500: AUCs 0.9 and 0.7 of 500, so FT = (0.9 - 0.7) / (1 - 0.7)
    assert transfer["bigleg"].estimate.mean == pytest.approx(2 / 3)
    assert "vanilla" not in transfer  # no reference run of vanilla
    text = write_results([ExperimentSpec("T", tmp_path)], tmp_path / "report", "x").read_text()
    assert "forward transfer bigleg" in text and "ref-bigleg seeds [1, 2]" in text
    assert "| ref-bigleg |" not in text  # references are not a setting of the table


def test_the_table_of_methods_gives_each_setting_s_task_means_per_experiment_with_a_baseline_of_its_own(
    tmp_path,
):
    """Forgetting averaged over the tasks, forward transfer over the tasks with reference runs;
    an experiment against another one's baseline (E) has no column of its own."""
    for seed, (plain, anchored) in enumerate([(300.0, 10.0), (320.0, 0.0), (280.0, 20.0)], 1):
        write_run(tmp_path / "A" / "lam-0" / f"seed-{seed}", plain)
        write_run(tmp_path / "A" / "ewc" / f"seed-{seed}", anchored)
        write_run(tmp_path / "E" / "kl-0.2" / f"seed-{seed}", anchored)
    write_reference(tmp_path / "A" / "ref-bigleg" / "seed-1", 100.0)
    write_reference(tmp_path / "A" / "ref-bigleg" / "seed-2", 300.0)
    specs = [ExperimentSpec("A", tmp_path / "A"), ExperimentSpec("E", tmp_path / "E", baseline="A/lam-0")]
    text = write_results(specs, tmp_path / "report", "x").read_text()
    methods = text.split("## Methods across experiments")[1].split("## Experiment A")[0]
    forgetting = methods.split("**Forgetting**:")[1].split("**Forward transfer**:")[0]
    # bigleg forgets 50 in every run (500 at its block's end, 450 at the run's): the task mean is
    # (vanilla's drop + 50) / 2
    assert "| setting | A |" in forgetting and "| E |" not in forgetting
    assert "| lam-0 | 175 [" in forgetting and "| ewc | 30 [" in forgetting
    assert "(n=3) |" in forgetting and "kl-0.2" not in forgetting
    # forward transfer: bigleg's alone (vanilla has no reference), the same for both settings
    transfer = methods.split("**Forward transfer**:")[1]
    assert (
        "| lam-0 | 0.67 [0.67, 0.67] (n=3) |" in transfer and "| ewc | 0.67 [0.67, 0.67] (n=3) |" in transfer
    )
    saved = json.loads((tmp_path / "report" / "results.json").read_text())["experiments"]["A"]["settings"]
    assert saved["ewc"]["task_means"]["forgetting_per_task"]["mean"] == pytest.approx(30.0)
    assert saved["lam-0"]["task_means"]["forward_transfer"]["mean"] == pytest.approx(2 / 3)
    alone = write_results(specs[1:], tmp_path / "alone", "x").read_text()
    assert "## Methods across experiments" not in alone  # no experiment with a baseline of its own


def _without_folder(result: ExperimentResult) -> ExperimentResult:
    return dataclasses.replace(result, folder="")


def test_an_archive_is_read_as_its_sweep_and_keeps_no_metrics_log_nor_checkpoint(tmp_path):
    sweep, archive = tmp_path / "sweep", tmp_path / "archive"
    for seed in (1, 2):
        write_run(sweep / "lam-0" / f"seed-{seed}", 300.0 + seed, flip_rate=0.1 * seed)
        write_run(sweep / "lam-1" / f"seed-{seed}", 10.0 * seed, warm=True)
    write_run(sweep / "lam-1" / "seed-3", 0.0, state="running")
    (sweep / "lam-0" / "seed-1" / contract.RUN_CHECKPOINT_FILE).write_bytes(b"weights")
    (sweep / "lam-0" / "seed-1.yaml").write_text("dpa_learner: {}\n")  # the trial file of the sweep
    alarms = '{"env_steps": 104, "outcome": "false alarm"}\n'
    (sweep / "lam-1" / "seed-2" / contract.ALARMS_FILE).write_text(alarms)  # (a detector's run has it)
    (sweep / "lam-0" / "seed-2" / contract.POLICY_FILE).write_bytes(b"the final policy")  # (a newer run's)

    outcome = archive_sweep(sweep, archive)

    assert outcome.added == ["lam-0/seed-1", "lam-0/seed-2", "lam-1/seed-1", "lam-1/seed-2"]
    assert outcome.unfinished == ["lam-1/seed-3"] and not outcome.same and not outcome.differ
    kept = {p.name for p in archive.glob("*/*/*")}
    assert kept == {
        contract.CONFIG_FILE,
        contract.RUN_FILE,
        contract.EVAL_FILE,
        TRAINING_FILE,
        contract.ALARMS_FILE,
        contract.POLICY_FILE,
    }
    assert (archive / "lam-1" / "seed-2" / contract.ALARMS_FILE).read_text() == alarms
    assert (archive / "lam-0" / "seed-2" / contract.POLICY_FILE).read_bytes() == b"the final policy"
    assert not (archive / "lam-0" / "seed-1" / contract.POLICY_FILE).exists()
    assert not (archive / "lam-1" / "seed-1" / contract.ALARMS_FILE).exists()
    assert [p.name for p in archive.glob("*/*.yaml")] == ["seed-1.yaml"]
    assert not list(archive.rglob(".*"))  # no staging left behind
    assert _without_folder(experiment_results(archive)) == _without_folder(experiment_results(sweep))
    assert experiment_results(archive).settings["lam-1"].warm_starts == [1, 1]


def test_a_rerun_with_other_numbers_is_reported_and_the_archived_run_is_kept(tmp_path):
    first, rerun, archive = tmp_path / "first", tmp_path / "rerun", tmp_path / "archive"
    for folder, drop, flip_rate in ((first, 300.0, 0.1), (rerun, 300.0, 0.1)):
        write_run(folder / "lam-0" / "seed-1", drop, flip_rate=flip_rate)
    write_run(first / "lam-0" / "seed-2", 300.0)
    write_run(rerun / "lam-0" / "seed-2", 299.0)  # another evaluation
    write_run(first / "lam-0" / "seed-3", 300.0, flip_rate=0.1)
    write_run(rerun / "lam-0" / "seed-3", 300.0, flip_rate=0.2)  # another training flip share
    write_run(first / "lam-0" / "seed-4", 300.0)
    (first / "lam-0" / "seed-4.yaml").write_text("dpa_learner: {ppo: {seed: 4}}\n")
    write_run(rerun / "lam-0" / "seed-4", 300.0)
    (rerun / "lam-0" / "seed-4.yaml").write_text("dpa_learner: {}\n")  # run by another trial file
    write_run(first / "lam-0" / "seed-5", 300.0, machines=["Intel Xeon; torch 2.13.0+cpu (AVX512)"])
    write_run(rerun / "lam-0" / "seed-5", 301.0, machines=["AMD EPYC; torch 2.13.0+cpu (AVX2)"])
    for seed in (1, 2):  # reruns that kept their final policy, which the first runs did not
        (rerun / "lam-0" / f"seed-{seed}" / contract.POLICY_FILE).write_bytes(b"policy %d" % seed)
    archive_sweep(first, archive)
    archived = (archive / "lam-0" / "seed-2" / contract.EVAL_FILE).read_bytes()

    outcome = archive_sweep(rerun, archive)

    assert outcome.same == ["lam-0/seed-1"] and not outcome.added  # no trial file: its numbers alone
    assert outcome.differ == [
        f"lam-0/seed-2 ({contract.EVAL_FILE})",
        f"lam-0/seed-3 ({TRAINING_FILE})",
        "lam-0/seed-4 (seed-4.yaml)",
        f"lam-0/seed-5 ({contract.EVAL_FILE}; ran on ['AMD EPYC; torch 2.13.0+cpu (AVX2)'], the archived "
        "run on ['Intel Xeon; torch 2.13.0+cpu (AVX512)'])",
    ]
    assert (archive / "lam-0" / "seed-2" / contract.EVAL_FILE).read_bytes() == archived
    # the same numbers: the rerun's policy is the archived run's; other numbers: it is not
    assert outcome.completed == [f"lam-0/seed-1/{contract.POLICY_FILE}"]
    assert (archive / "lam-0" / "seed-1" / contract.POLICY_FILE).read_bytes() == b"policy 1"
    assert not (archive / "lam-0" / "seed-2" / contract.POLICY_FILE).exists()
    write_run(tmp_path / "check" / "lam-0" / "seed-4", 300.0)  # a cell rerun from the archived trial file
    assert archive_sweep(tmp_path / "check", archive).same == ["lam-0/seed-4"]
    (archive / "lam-0" / "seed-1" / TRAINING_FILE).write_text('{"updates": 2')  # cut short
    with pytest.raises(StateFileError, match="training.json is not a training summary: not JSON"):
        experiment_results(archive)
    with pytest.raises(ArchiveError, match="not a sweep"):
        archive_sweep(tmp_path / "archive" / "lam-0" / "seed-1", tmp_path / "elsewhere")


def test_the_archived_trial_file_names_the_checkout_s_morphology_file_not_the_machine_s(tmp_path):
    """A sweep writes absolute paths; the archive in a checkout keeps the path from its root
    when the checkout holds the same file, so the cell reruns from any clone."""
    machine, repo = tmp_path / "runs" / "lanes-repo", tmp_path / "clone"
    for root in (machine, repo):
        (root / "config").mkdir(parents=True)
        (root / "config" / "morphologies.yaml").write_text(
            "morphologies: {backward: {run_direction: -1.0}}\n"
        )
    (repo / ".git").mkdir()
    (machine / "config" / "other.yaml").write_text("morphologies: {}\n")  # the clone has no such file
    sweep, archive = tmp_path / "runs" / "B", repo / "docs" / "archive" / "B"

    def trial(seed, morphologies):
        write_run(sweep / "lam-0" / f"seed-{seed}", 300.0)
        text = f"dpa_sim:\n  ros__parameters:\n    morphology_file: {morphologies}\n    seed: {seed}\n"
        (sweep / "lam-0" / f"seed-{seed}.yaml").write_text(text)

    trial(1, machine / "config" / "morphologies.yaml")
    trial(2, machine / "config" / "other.yaml")
    assert archive_sweep(sweep, archive).added == ["lam-0/seed-1", "lam-0/seed-2"]
    kept = yaml.safe_load((archive / "lam-0" / "seed-1.yaml").read_text())["dpa_sim"]["ros__parameters"]
    assert kept == {"morphology_file": "config/morphologies.yaml", "seed": 1}
    other = yaml.safe_load((archive / "lam-0" / "seed-2.yaml").read_text())["dpa_sim"]["ros__parameters"]
    assert other["morphology_file"] == str(machine / "config" / "other.yaml")  # nothing to name it by
    assert archive_sweep(sweep, archive).same == ["lam-0/seed-1", "lam-0/seed-2"]  # compared the same way
    (machine / "config" / "morphologies.yaml").write_text("morphologies: {}\n")  # not the clone's any more
    assert archive_sweep(sweep, archive).differ == ["lam-0/seed-1 (seed-1.yaml)"]


def test_the_archive_keeps_a_copy_of_the_morphology_file_a_run_read_and_leaves_out_one_whose_file_is_gone(
    tmp_path,
):
    machine, sweep, archive = tmp_path / "machine", tmp_path / "sweep", tmp_path / "archive"
    machine.mkdir()
    bodies = machine / "morphologies.yaml"
    bodies.write_text("bodies: {halfcheetah: {backward: {run_direction: -1.0}}}\n")
    for seed, named in ((1, bodies), (2, machine / "gone.yaml"), (3, "")):
        config = json.loads(json.dumps(CONFIG))
        config[contract.SIM_NODE.name]["morphology_file"] = str(named)
        write_run(sweep / "lam-0" / f"seed-{seed}", 300.0, config=config)
    outcome = archive_sweep(sweep, archive)
    assert outcome.added == ["lam-0/seed-1", "lam-0/seed-3"]
    assert len(outcome.unreadable) == 1 and "gone.yaml is gone: " in outcome.unreadable[0]
    kept = archive / "lam-0" / "seed-1" / contract.MORPHOLOGY_COPY_FILE
    assert kept.read_bytes() == bodies.read_bytes()
    assert not (archive / "lam-0" / "seed-3" / contract.MORPHOLOGY_COPY_FILE).exists()  # it read none


@pytest.mark.parametrize(
    "text",
    [
        "dpa_sim: [unclosed\n",  # not YAML
        "- a list\n",  # YAML, not a parameter file
        "dpa_learner:\n  ros__parameters: {seed: 1}\n",  # no sim section
        "dpa_sim:\n  ros__parameters: {seed: 1}\n",  # no morphology file named
        "dpa_sim:\n  ros__parameters: {morphology_file: config/morphologies.yaml}\n",  # relative already
        "dpa_sim:\n  ros__parameters: {morphology_file: /nowhere/config/morphologies.yaml}\n",  # not here
    ],
)
def test_a_trial_file_with_nothing_to_make_portable_is_archived_as_it_is(tmp_path, text):
    repo = tmp_path / "clone"
    (repo / "config").mkdir(parents=True)
    (repo / "config" / "morphologies.yaml").write_text("morphologies: {}\n")
    trial = tmp_path / "seed-1.yaml"
    trial.write_text(text)
    assert portable_trial_file(trial, repo) == text.encode()
    assert portable_trial_file(trial, None) == text.encode()  # outside a checkout


def test_a_finished_run_with_a_corrupt_file_is_left_out_of_the_archive_and_refused_by_the_report(tmp_path):
    sweep, archive = tmp_path / "sweep", tmp_path / "archive"
    for seed in (1, 2, 3):
        write_run(sweep / "lam-0" / f"seed-{seed}", 300.0)
    with open(sweep / "lam-0" / "seed-2" / contract.EVAL_FILE, "a") as f:
        f.write("[1, 2]\n")  # a whole line that is not an evaluation
    (sweep / "lam-0" / "seed-3" / contract.RUN_FILE).write_text('{"state": "fini')

    outcome = archive_sweep(sweep, archive)

    assert outcome.added == ["lam-0/seed-1"] and not outcome.unfinished
    evals = sweep / "lam-0" / "seed-2" / contract.EVAL_FILE
    assert outcome.unreadable == [
        f"lam-0/seed-2 ({evals} line 13 is not a record "  # 12 evaluations, then the bad line
        "(EvalResult: 'list' object has no attribute 'items'))",
        f"lam-0/seed-3 ({sweep / 'lam-0' / 'seed-3' / contract.RUN_FILE} is not a run status: "
        "not JSON (truncated or damaged?))",
    ]
    with pytest.raises(StateFileError, match="seed-3/run.json is not a run status"):
        experiment_results(sweep)
    (sweep / "lam-0" / "seed-3" / contract.RUN_FILE).unlink()  # no run.json: not a run, left out
    with pytest.raises(RecordLogError, match="seed-2/eval.jsonl line 13 is not a record"):
        experiment_results(sweep)
    (sweep / "lam-0" / "seed-2" / contract.CONFIG_FILE).write_text("{")
    with pytest.raises(StateFileError, match="seed-2/config.json is not a run configuration: not JSON"):
        experiment_results(sweep)
