"""Every node's parameter file in config/ is valid and documents each parameter at its default."""

from pathlib import Path

import pytest

from dpa_detector.config import DetectorConfig
from dpa_evaluator.config import EvaluatorConfig
from dpa_msgs_py.contract import (
    DETECTOR_NODE,
    EVALUATOR_NODE,
    LEARNER_NODE,
    RECORDER_NODE,
    SIM_NODE,
    SWEEP_SECTION,
)
from dpa_msgs_py.params import load_params, params_of, read_params_file, to_flat
from dpa_recorder.recorder_config import RecorderConfig
from dpa_sim.config import SimConfig

EXPERIMENTS = Path(__file__).resolve().parents[1] / "config" / "experiments"


@pytest.mark.parametrize(
    "file, node, cls",
    [
        ("sim.yaml", SIM_NODE.name, SimConfig),
        ("recorder.yaml", RECORDER_NODE.name, RecorderConfig),
        ("detector.yaml", DETECTOR_NODE.name, DetectorConfig),
        ("evaluator.yaml", EVALUATOR_NODE.name, EvaluatorConfig),
    ],
)
def test_shipped_parameter_file_lists_every_parameter_at_its_default(repo_root, file, node, cls):
    path = repo_root / "config" / file
    assert set(read_params_file(path, node)) == {p.name for p in params_of(cls)}
    cfg = load_params(cls, path, node)
    cfg.validate()
    assert to_flat(cfg) == to_flat(cls())  # the file documents the defaults


@pytest.mark.parametrize(
    "file",
    [
        "experiments/default.yaml",
        "experiments/paper_halfcheetah.yaml",
        "experiments/a_vanilla_bigleg.yaml",
        "experiments/a1_single_task.yaml",
        "experiments/a20_paper_length.yaml",
        "experiments/b_forward_backward.yaml",
        "experiments/b2_task_input.yaml",
        "experiments/d_flips.yaml",
        "experiments/e_unsupervised.yaml",
        "experiments/e2_unsupervised.yaml",
        "experiments/f_three_bodies.yaml",
        "probes/three_bodies.yaml",
        "learner.yaml",
        "learner_tuned.yaml",
    ],
)
def test_experiment_files_load_for_every_node(repo_root, file, monkeypatch):
    from dpa_bringup.run_plan import load_plan
    from dpa_learner.config import LearnerConfig

    monkeypatch.chdir(repo_root)  # the files name other files relative to it, as they are run

    path = repo_root / "config" / file
    for node, cls in (
        (SIM_NODE.name, SimConfig),
        (LEARNER_NODE.name, LearnerConfig),
        (DETECTOR_NODE.name, DetectorConfig),
        (RECORDER_NODE.name, RecorderConfig),
    ):
        load_params(cls, path, node).validate()
    load_plan(path)  # and every node's section in the run plan of dpa up, dpa train and the launch file


@pytest.mark.parametrize("file", sorted(p.name for p in EXPERIMENTS.glob("*.yaml")))
def test_every_setting_of_a_shipped_sweep_makes_a_valid_run_file(repo_root, file, monkeypatch):
    import yaml

    from dpa_bringup.run_plan import plan_from_doc
    from dpa_bringup.sweep import derive_experiment
    from dpa_bringup.sweep_config import SweepConfig, settings_of

    monkeypatch.chdir(repo_root)
    path = EXPERIMENTS / file
    sweep = load_params(SweepConfig, path, SWEEP_SECTION)
    doc = yaml.safe_load(path.read_text())
    for setting in settings_of(sweep, load_params(SimConfig, path, SIM_NODE.name).schedule()):
        plan_from_doc(derive_experiment(doc, setting, sweep.seeds[0]), f"{file} {setting.name}")


def test_the_evaluator_keeps_the_sims_reward_shaping_but_never_cuts_an_episode_at_a_flip(tmp_path):
    import yaml

    from dpa_bringup.run_plan import load_plan
    from dpa_sim.config import FlipOptions

    flip = {"head_contact_penalty": 2.0, "terminate_on_flip": True, "head_height_bonus": 0.5}
    path = tmp_path / "run.yaml"
    path.write_text(yaml.safe_dump({SIM_NODE.name: {"ros__parameters": {"flip": flip}}}))
    plan = load_plan(path)
    assert plan.sim.flip.terminate_on_flip  # the training episodes end at a flip
    assert plan.evaluator.flip == FlipOptions(
        head_contact_penalty=2.0, terminate_on_flip=False, head_height_bonus=0.5
    )


@pytest.mark.parametrize(
    "learner, message",
    [
        ({"task_input": True, "task_source": "detector"}, "task_input needs task_source 'oracle'"),
        ({"task_input": True, "anchor": {"tasks": ["vanilla"], "tau": [1.0]}}, r"tasks \['bigleg'\]"),
    ],
)
def test_a_policy_that_sees_the_task_needs_oracle_labels_and_a_slot_for_every_body(
    tmp_path, learner, message
):
    import yaml

    from dpa_bringup.run_plan import load_plan

    path = tmp_path / "run.yaml"
    sim = {"tasks": ["vanilla", "bigleg"]}
    path.write_text(
        yaml.safe_dump(
            {SIM_NODE.name: {"ros__parameters": sim}, LEARNER_NODE.name: {"ros__parameters": learner}}
        )
    )
    with pytest.raises(ValueError, match=message):
        load_plan(path)


def test_every_archived_cell_resolves_its_bodies_from_the_checkout_alone(repo_root):
    """What the report's figures, `dpa watch` and `dpa recheck` need of a published cell: its
    run's bodies, from the archive's copy where the run read a morphology file (the path its
    config.json names was the machine's that ran it)."""
    from dpa_evaluator.policy_source import run_sim_config
    from dpa_sim.morphology import resolve_morphologies

    cells = sorted((repo_root / "docs" / "results" / "archive").glob("*/*/seed-*/config.json"))
    assert len(cells) > 100
    for config in cells:
        sim = run_sim_config(config.parent)
        if sim.morphology_file:
            assert Path(sim.morphology_file).parent == config.parent, config  # the copy, not the path
        assert set(resolve_morphologies(list(sim.tasks), sim.morphology_file, sim.robot)) == set(sim.tasks)
