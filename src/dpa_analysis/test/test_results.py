"""The results report from sweep folders: run folders written in their real formats with
evaluations whose forgetting is known, read back by `dpa_analysis.results`."""

import json

import pytest

from dpa_analysis.results import (
    ExperimentSpec,
    NotAnExperiment,
    difference,
    experiment_results,
    verdict,
    write_results,
)
from dpa_msgs_py import contract
from dpa_msgs_py.record_log import MetricsLog
from dpa_msgs_py.records import EvalResult, PPOStats, UpdateStats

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


def write_run(folder, drop: float, state="finished", flip_rate=0.1):
    """Three blocks (vanilla, bigleg, vanilla); vanilla learned to 1000 and bigleg to 500 in
    their first blocks; while bigleg trains, vanilla falls by `drop`."""
    folder.mkdir(parents=True)
    (folder / "config.json").write_text(json.dumps(CONFIG))
    (folder / contract.RUN_FILE).write_text(json.dumps({"state": state, "commit": "abc", "wall_s": 3600.0}))
    metrics = MetricsLog(folder / contract.METRICS_FILE)
    for update in (1, 2):
        skipped = vars(PPOStats.skipped())
        metrics.write(UpdateStats(**skipped, update=update, env_steps=100 * update, flip_rate=flip_rate))
    metrics.close()
    points = {  # env-step: (vanilla, bigleg)
        50: (500.0, 100.0),
        100: (1000.0, 200.0),
        150: (1000.0 - drop / 2, 400.0),
        200: (1000.0 - drop, 500.0),
        250: (1000.0, 450.0),
        300: (1100.0, 450.0),
    }
    log = MetricsLog(folder / contract.EVAL_FILE)
    for k, (t, returns) in enumerate(points.items()):
        trained = "bigleg" if 100 < t <= 200 else "vanilla"
        for task, r in zip(("vanilla", "bigleg"), returns):
            log.write(EvalResult(k, t, k, trained, task, True, 5, r, 1.0, r - 1, r + 1, r, 0.0))
    log.close()


def test_forgetting_and_its_difference_to_plain_ppo_come_out_as_written(tmp_path):
    for seed, (plain, anchored) in enumerate([(300.0, 10.0), (320.0, 0.0), (280.0, 20.0)], 1):
        write_run(tmp_path / "lam-0" / f"seed-{seed}", plain)
        write_run(tmp_path / "lam-1" / f"seed-{seed}", anchored, flip_rate=0.2)
        write_run(tmp_path / "lam-9" / f"seed-{seed}", plain)  # the same as plain PPO
    write_run(tmp_path / "lam-1" / "seed-4", 999.0, state="running")  # unfinished: not counted

    result = experiment_results(tmp_path)
    assert list(result["settings"]) == ["lam-0", "lam-1", "lam-9"]  # plain PPO first
    assert result["protocol"]["blocks"] == 3 and result["wall_hours"] == pytest.approx(9.0)
    plain, anchored = result["settings"]["lam-0"], result["settings"]["lam-1"]
    assert anchored["seeds"] == [1, 2, 3]
    forgetting = anchored["metrics"]["forgetting_per_task"]["vanilla"]
    assert forgetting["estimate"]["mean"] == pytest.approx(10.0)
    assert plain["metrics"]["forgetting_per_task"]["vanilla"]["estimate"]["mean"] == pytest.approx(300.0)
    assert forgetting["vs_baseline"]["mean"] == pytest.approx(-290.0)
    assert forgetting["vs_baseline"]["ci_high"] < 0 and forgetting["verdict"] == "better"
    same = result["settings"]["lam-9"]["metrics"]["forgetting_per_task"]["vanilla"]
    assert same["vs_baseline"]["mean"] == 0.0 and same["verdict"] == "no difference"
    worst = anchored["metrics"]["worst_retention_per_task"]["vanilla"]["estimate"]["mean"]
    assert worst == pytest.approx(0.99)
    assert anchored["train_flip_share"]["mean"] == pytest.approx(0.2)
    assert [p["env_steps"] for p in plain["curves"]["vanilla"]] == [50, 100, 150, 200, 250, 300]

    readme = write_results([ExperimentSpec("T", tmp_path)], tmp_path / "report", "dpa report T=x")
    text = readme.read_text()
    assert "## Experiment T" in text and "![evaluated returns](T_curves.png)" in text
    assert "forgetting vanilla -290 [" in text and "better" in text and "no difference" in text
    assert (tmp_path / "report" / "T_curves.png").stat().st_size > 10_000
    saved = json.loads((tmp_path / "report" / "results.json").read_text())
    assert saved["experiments"]["T"]["settings"]["lam-1"]["seeds"] == [1, 2, 3]


def test_a_difference_needs_two_seeds_a_side_and_an_empty_folder_is_no_experiment(tmp_path):
    assert verdict(difference([1.0], [2.0, 3.0]), True) == "too few seeds"
    assert verdict(difference([1.0, 1.1, 0.9], [5.0, 5.1, 4.9]), True) == "better"
    assert verdict(difference([1.0, 1.1, 0.9], [5.0, 5.1, 4.9]), False) == "worse"
    with pytest.raises(NotAnExperiment, match="no finished run"):
        experiment_results(tmp_path)
