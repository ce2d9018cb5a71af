"""The typed configs of a run, from an experiment file and the command line's overrides.

`dpa train`, `dpa up`, `dpa sweep` and the benches read their run files here. It imports no
torch, MuJoCo or rclpy, so a bad file is refused before anything heavy loads.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

from dpa_detector.config import DetectorConfig, load_detector_config
from dpa_evaluator.config import EvaluatorConfig
from dpa_learner.config import LearnerConfig
from dpa_msgs_py import contract
from dpa_msgs_py.params import ConfigError, from_flat, load_params
from dpa_runtime import float_kernels
from dpa_sim.config import SimConfig


@dataclass
class TrainOverrides:
    """The command line's overrides of the config file (None: keep the file's value)."""

    seed: int | None = None
    total_steps: int | None = None
    switch_every: int | None = None
    anchor_lambda: float | None = None
    anchor_tau: float | None = None
    task: str | None = None  # the task the sim starts on (a single-task reference run: with switch_every 0)


def load_run_config(path: str | Path | None, o: TrainOverrides) -> tuple[SimConfig, LearnerConfig]:
    sim = load_params(SimConfig, path, contract.SIM_NODE.name)
    learner = load_params(LearnerConfig, path, contract.LEARNER_NODE.name)
    sim_over: dict = {}
    learner_over: dict = {}
    if o.seed is not None:
        sim_over["seed"] = o.seed
        learner_over["ppo.seed"] = o.seed
    if o.total_steps is not None:
        learner_over["total_env_steps"] = o.total_steps
    if o.switch_every is not None:
        sim_over["switch_every"] = o.switch_every
    if o.task is not None:
        sim_over["initial_task"] = o.task
    if o.anchor_lambda is not None:
        learner_over["anchor.lam"] = o.anchor_lambda
    if o.anchor_tau is not None:
        learner_over["anchor.tau"] = [o.anchor_tau] * len(learner.anchor.tasks)
        learner_over["anchor.default_tau"] = o.anchor_tau
    sim = from_flat(SimConfig, sim_over, base=sim)
    learner = from_flat(LearnerConfig, learner_over, base=learner)
    sim.validate()
    learner.validate()
    check_task_input(sim, learner)
    return sim, learner


def check_task_input(sim: SimConfig, learner: LearnerConfig) -> None:
    """A policy that sees the task has a slot for each of anchor.tasks: every body the sim
    runs (and the evaluator evaluates) must have one."""
    missing = [t for t in sim.tasks if t not in learner.anchor.tasks]
    if learner.task_input and missing:
        raise ConfigError(
            f"dpa_learner.task_input: the sim's tasks {missing} are not in anchor.tasks "
            f"{list(learner.anchor.tasks)}, so the policy would have no input for them"
        )


def _run_float_kernels(node: str, asked: str, learner: LearnerConfig) -> str:
    """The float kernels of a run's `node`: the learner's, since one run runs one kind
    (dpa_runtime.float_kernels). The node's own setting may leave them to the run or repeat them."""
    if asked not in (float_kernels.FROM_ENVIRONMENT, learner.float_kernels):
        raise ConfigError(
            f"{node}.float_kernels is {asked!r} but {contract.LEARNER_NODE.name}.float_kernels is "
            f"{learner.float_kernels!r}: every node of a run runs the learner's; set them there"
        )
    return learner.float_kernels


def load_evaluator_config(path: str | Path | None, sim: SimConfig, learner: LearnerConfig) -> EvaluatorConfig:
    """The file's `dpa_evaluator` section, with the bodies the sim has (every task of the
    experiment, its morphology file, episode length and reward shaping against flips) and
    the learner's float kernels."""
    config = load_params(EvaluatorConfig, path, contract.EVALUATOR_NODE.name)
    config.tasks, config.morphology_file = list(sim.tasks), sim.morphology_file
    config.float_kernels = _run_float_kernels(contract.EVALUATOR_NODE.name, config.float_kernels, learner)
    # The sim's reward shaping, but episodes never cut at a flip: every setting's evaluated
    # returns are whole episodes of the same task (experiment D compares termination with none).
    config.max_episode_steps = sim.max_episode_steps
    config.flip = dataclasses.replace(sim.flip, terminate_on_flip=False)
    config.validate()
    return config


def load_run_detector_config(path: str | Path | None, learner: LearnerConfig) -> DetectorConfig:
    """The file's `dpa_detector` section, validated, with the learner's float kernels."""
    config = load_detector_config(path)
    config.float_kernels = _run_float_kernels(contract.DETECTOR_NODE.name, config.float_kernels, learner)
    return config
