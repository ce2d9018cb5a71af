"""A sweep's single-task reference runs take their length from the experiment's schedule."""

from __future__ import annotations

from pathlib import Path

import pytest

from dpa_bringup.run_plan import plan_from_doc
from dpa_bringup.sweep import derive_experiment
from dpa_bringup.sweep_config import SweepConfig, settings_of
from dpa_msgs_py import contract
from dpa_msgs_py.task_schedule import TaskSchedule

SIM = contract.SIM_NODE.name
THREE = ["vanilla", "bigleg", "longlegs"]  # longlegs is in config/morphologies.yaml
MORPHOLOGIES = str(Path(__file__).resolve().parents[3] / "config" / "morphologies.yaml")


def experiment(**sim) -> dict:
    return {SIM: {"ros__parameters": {"tasks": THREE, "morphology_file": MORPHOLOGIES, **sim}}}


def test_a_reference_run_is_its_tasks_first_block_alone_in_a_blocks_experiment():
    blocks = ["vanilla:3000", "bigleg:1000", "longlegs:2000", "bigleg:500"]
    doc = experiment(blocks=blocks)
    schedule = TaskSchedule.of(THREE, "vanilla", blocks=blocks)
    (reference,) = settings_of(SweepConfig(lambdas=[], references=["bigleg"]), schedule)
    plan = plan_from_doc(derive_experiment(doc, reference, seed=1))
    assert reference.name == "ref-bigleg" and plan.learner.total_env_steps == 1000  # its first block
    assert plan.sim.initial_task == "bigleg" and not plan.sim.schedule().switches  # alone, no switch


def test_a_reference_needs_a_block_of_its_task():
    schedule = TaskSchedule.of(THREE, "vanilla", blocks=["vanilla:3000", "bigleg:1000"])
    with pytest.raises(ValueError, match="no block of the experiment's schedule trains 'longlegs'"):
        settings_of(SweepConfig(lambdas=[], references=["longlegs"]), schedule)
    with pytest.raises(ValueError, match="references need the experiment's switch_every or blocks"):
        settings_of(SweepConfig(lambdas=[], references=["bigleg"]), TaskSchedule.of(THREE, "vanilla"))
