"""The run plan: one builder of every launcher's nodes, one set of override rules."""

from __future__ import annotations

import pytest
import yaml

from dpa_bringup.run_plan import (
    RunFolders,
    RunOverrides,
    load_plan,
    override,
    plan_for_training,
    plan_from_doc,
    up_plan,
)
from dpa_msgs_py import contract
from dpa_msgs_py.params import ConfigError

SIM, LEARNER, DETECTOR = contract.SIM_NODE.name, contract.LEARNER_NODE.name, contract.DETECTOR_NODE.name


def section(**params) -> dict:
    return {"ros__parameters": params}


def test_the_overrides_apply_in_one_order_the_flags_then_the_setting_then_the_seed():
    doc = {SIM: section(seed=7, switch_every=1000), LEARNER: section(anchor={"lam": 0.5})}
    setting = {SIM: {"switch_every": 0, "seed": 99}, LEARNER: {"anchor": {"schedule": "kl_target"}}}
    out = override(doc, RunOverrides(seed=3, switch_every=500, anchor_tau=2.0, setting=setting))
    sim, learner = out[SIM]["ros__parameters"], out[LEARNER]["ros__parameters"]
    assert sim["switch_every"] == 0  # the setting after the flag: a reference run is one block
    assert sim["seed"] == 3 and learner["ppo"]["seed"] == 3  # the seed last, whatever the setting says
    assert learner["anchor"] == {"lam": 0.5, "schedule": "kl_target", "tau": [2.0, 2.0], "default_tau": 2.0}
    assert doc[SIM]["ros__parameters"] == {"seed": 7, "switch_every": 1000}  # the document is not changed


def test_switch_every_from_the_command_line_replaces_the_files_blocks():
    doc = {SIM: section(blocks=["vanilla:300", "bigleg:100"])}
    for every, switches in ((0, False), (200, True)):
        plan = plan_from_doc(override(doc, RunOverrides(switch_every=every, task="bigleg")))
        assert plan.sim.initial_task == "bigleg" and not plan.sim.blocks
        assert plan.sim.schedule().switches == switches
    assert plan_from_doc(doc).sim.schedule().next_switch(0) == 300  # the file's, without the flag


def test_a_misspelled_parameter_or_section_is_refused_and_a_node_only_one_is_a_field():
    with pytest.raises(ConfigError, match="wait_for_evaluatr"):
        plan_from_doc({LEARNER: section(wait_for_evaluatr=True)}, "run.yaml")
    with pytest.raises(ConfigError, match=r"unknown sections \['dpa_lerner'\]"):
        plan_from_doc({"dpa_lerner": section(seed=1)}, "run.yaml")
    plan = plan_from_doc({LEARNER: section(out_dir="somewhere", wait_for_evaluator=True)})
    assert plan.learner.out_dir == "somewhere" and plan.learner.wait_for_evaluator


def test_every_launcher_starts_the_nodes_in_one_order_and_a_training_only_the_ones_it_needs(tmp_path):
    full = plan_from_doc({})
    assert full.start_order() == [
        contract.RECORDER_NODE,
        contract.DETECTOR_NODE,
        contract.EVALUATOR_NODE,
        contract.LEARNER_NODE,
        contract.SIM_NODE,
    ]
    assert plan_for_training(full).start_order() == [
        contract.EVALUATOR_NODE,
        contract.LEARNER_NODE,
        contract.SIM_NODE,
    ]
    follows = plan_from_doc({LEARNER: section(task_source="detector", eval_every=0)})
    assert plan_for_training(follows).start_order() == [
        contract.DETECTOR_NODE,
        contract.LEARNER_NODE,
        contract.SIM_NODE,
    ]
    with pytest.raises(ConfigError, match="dpa_up.detector is false"):
        plan_from_doc(
            {LEARNER: section(task_source="detector"), contract.UP_SECTION: section(detector=False)}
        )


def test_the_parameter_file_gives_every_node_its_whole_config_and_the_runs_places(tmp_path):
    experiment = tmp_path / "run.yaml"
    experiment.write_text(yaml.safe_dump({SIM: section(tasks=["vanilla", "bigleg"], num_envs=4)}))
    folders = RunFolders(tmp_path)
    plan = up_plan(experiment, folders)
    plan.write_params(folders.params)
    params = yaml.safe_load(folders.params.read_text())
    assert list(params) == [n.name for n in plan.start_order()]
    assert params[contract.EVALUATOR_NODE.name]["ros__parameters"]["tasks"] == ["vanilla", "bigleg"]
    learner = params[LEARNER]["ros__parameters"]
    assert learner["out_dir"] == str(folders.learner) and learner["wait_for_evaluator"] is True
    assert params[DETECTOR]["ros__parameters"]["checkpoint_file"] == str(folders.detector_checkpoint)
    assert params[SIM]["ros__parameters"]["progress_file"] == str(folders.sim_progress)
    # the sim's first batch waits for the recorder: a short run's episodes reach the bag
    assert params[SIM]["ros__parameters"]["wait_for_recorder_s"] > 0
    assert plan_for_training(plan).placed(tmp_path / "train").sim.wait_for_recorder_s == 0
    assert params[contract.RECORDER_NODE.name]["ros__parameters"]["out_dir"] == str(folders.bag)
    # what the nodes read back is the plan itself
    assert load_plan(folders.params).sim == plan.sim


def test_the_evaluator_follows_the_sims_bodies_and_refuses_kernels_other_than_the_learners():
    plan = plan_from_doc({SIM: section(tasks=["vanilla"], max_episode_steps=300)})
    assert plan.evaluator.tasks == ["vanilla"] and plan.evaluator.max_episode_steps == 300
    with pytest.raises(ConfigError, match="every node of a run runs the learner's"):
        plan_from_doc({LEARNER: section(float_kernels="native"), DETECTOR: section(float_kernels="portable")})
