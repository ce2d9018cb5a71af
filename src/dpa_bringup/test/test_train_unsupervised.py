"""`dpa train` in the unsupervised setting: batches are relabelled with the detector's tasks.

The stream here is random actions (a learning policy is harder for the detector: see the
scoreboard); what is tested is that in-process training hands the learner the labels of the
real dynamics detector, switch for switch, never the sim's names.
"""

import dataclasses
import json

import numpy as np
import pytest

from dpa_bringup.task_labeller import TaskLabeller
from dpa_detector.config import DetectorConfig
from dpa_learner.config import LearnerConfig
from dpa_msgs_py.params import from_flat
from dpa_sim.config import SimConfig
from dpa_sim.sim_session import SimSession

SWITCH_EVERY = 12_288


@pytest.mark.slow  # trains
def test_in_process_batches_carry_the_detectors_labels(tmp_path):
    learner = from_flat(LearnerConfig, {"task_source": "detector", "detector_method": "dynamics"})
    detector = DetectorConfig(methods=["dynamics"])
    detector.dynamics = dataclasses.replace(
        detector.dynamics,
        hidden_size=64,
        warmup_steps=8_000,
        warmup_train_every=4,
        calibration_steps=2_048,
        confirm_steps=1_024,
    )
    label = TaskLabeller(learner, detector, tmp_path / "changes.jsonl", tmp_path / "alarms.jsonl")
    session = SimSession(SimConfig(num_envs=16, switch_every=SWITCH_EVERY, seed=4))
    rng = np.random.default_rng(4)
    seen = []
    batch = session.current.batch
    while batch.env_steps < 2 * SWITCH_EVERY + 5_200:
        labelled = label(batch)
        seen.append((batch.env_steps, batch.task, labelled.task))
        batch = session.step(rng.uniform(-1, 1, size=(16, 6))).batch
    assert {t for _, _, t in seen} == {"task_0", "task_1"}  # back to task_0 after bigleg -> vanilla
    first = min(s for s, _, lt in seen if lt == "task_1")
    assert SWITCH_EVERY < first <= SWITCH_EVERY + 5_000
    assert all(t == "vanilla" for s, t, lt in seen if lt == "task_0" and s < SWITCH_EVERY)
    back = min(s for s, _, lt in seen if lt == "task_0" and s > first)
    assert 2 * SWITCH_EVERY < back <= 2 * SWITCH_EVERY + 5_000
    # Each change is logged, and beside it what the detector weighed to make it.
    logged = [json.loads(line) for line in (tmp_path / "changes.jsonl").read_text().splitlines()]
    alarms = [json.loads(line) for line in (tmp_path / "alarms.jsonl").read_text().splitlines()]
    decided = [(a["env_steps"], a["to_task"], a["outcome"]) for a in alarms if a["outcome"] != "false alarm"]
    assert decided == [(c["env_steps"], c["to_task"], o) for c, o in zip(logged, ("new task", "known task"))]
    assert set(alarms[-1]["misfits"]) == {"task_0", "task_1"}


def test_a_run_files_detector_section_reaches_both_settings(tmp_path):
    import yaml

    from dpa_bringup.run_plan import RunOverrides, load_plan, plan_for_training
    from dpa_detector.config import load_detector_config

    run_file = tmp_path / "run.yaml"
    run_file.write_text(
        yaml.safe_dump({"dpa_detector": {"ros__parameters": {"dynamics": {"hidden_size": 32}}}})
    )
    follows = RunOverrides(setting={"dpa_learner": {"task_source": "detector"}})
    detector = load_plan(run_file, follows).detector  # what in-process training uses
    assert (
        detector.dynamics.hidden_size == 32 and detector.dynamics.cusum_h == DetectorConfig().dynamics.cusum_h
    )
    params = tmp_path / "params.yaml"  # what detector_node gets with --ros
    plan_for_training(load_plan(run_file, follows)).write_params(params)
    assert (
        yaml.safe_load(params.read_text())["dpa_detector"]["ros__parameters"]["dynamics"]["hidden_size"] == 32
    )
    plan_for_training(load_plan(run_file)).write_params(params)  # an oracle run: no detector
    assert "dpa_detector" not in yaml.safe_load(params.read_text())
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({"dpa_detector": {"ros__parameters": {"dynamics": {"cusum_h": -1.0}}}}))
    with pytest.raises(ValueError, match="cusum_h"):
        load_detector_config(bad)
