"""A run plan: an experiment file, with the command line's overrides, as every node's typed
config and the order the nodes start in.

`dpa up`, `dpa train` (in-process and `--ros`), `dpa sweep` and `launch/dpa.launch.py` all
build their runs here, so they start the same nodes with the same parameters in the same
order, and refuse the same files. The overrides are applied to the experiment's document
(`override`), once, by one set of rules; the typed configs are then read from it. It imports
no torch, MuJoCo or rclpy: a bad file is refused before anything heavy loads.
"""

from __future__ import annotations

import copy
import dataclasses
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from dpa_bringup.run_overrides import RunOverrides
from dpa_detector.config import DetectorConfig
from dpa_evaluator.config import EvaluatorConfig
from dpa_learner.config import LearnerConfig
from dpa_msgs_py import contract
from dpa_msgs_py.contract import NodeInfo
from dpa_msgs_py.params import (
    ConfigError,
    from_flat,
    nest,
    option,
    read_params_doc,
    section_params,
    to_flat,
)
from dpa_recorder.recorder_config import RecorderConfig
from dpa_runtime import float_kernels
from dpa_sim.config import SimConfig


@dataclass
class UpConfig:
    """The `dpa_up` section: which optional nodes run, and how the run is supervised."""

    detector: bool = option(True, "run detector_node (needed when the learner follows a detector)")
    record: bool = option(True, "run recorder_node: the bag under OUT/bag")
    analyse: bool = option(True, "when the run ends, turn the bag into OUT/report")
    timeout_s: float = option(0.0, "stop the run after this many seconds (0: when the learner is done)")
    max_restarts: int = option(
        3, "a node that dies is started again up to this many times (0: the run ends with it)"
    )
    restart_backoff_s: float = option(1.0, "wait before a node's first restart, doubled for each further one")

    def validate(self) -> None:
        if self.timeout_s < 0 or self.max_restarts < 0 or self.restart_backoff_s < 0:
            raise ValueError(
                "timeout_s, max_restarts and restart_backoff_s must be >= 0, got "
                f"{self.timeout_s}, {self.max_restarts}, {self.restart_backoff_s}"
            )


NODES = (
    contract.SIM_NODE,
    contract.LEARNER_NODE,
    contract.DETECTOR_NODE,
    contract.RECORDER_NODE,
    contract.EVALUATOR_NODE,
)
RECORDER_MATCH_S = 60.0  # a sim waits at most this long for the recorder (a busy machine: seconds)
# The sections an experiment file may have: the nodes', the launchers', and ROS's wildcard.
SECTIONS = {*(n.name for n in NODES), contract.UP_SECTION, contract.SWEEP_SECTION, "/**"}


def _params(doc: dict, node: str) -> dict:
    section = doc.setdefault(node, {})
    if not isinstance(section, dict):
        raise ConfigError(f"'{node}' needs a 'ros__parameters' mapping")
    return section.setdefault("ros__parameters", {})


def _merge(into: dict, changes: dict) -> None:
    """`changes` written into `into`, mapping by mapping (copied: a setting serves every seed)."""
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(into.get(key), dict):
            _merge(into[key], value)
        else:
            into[key] = copy.deepcopy(value)


def override(doc: dict, o: RunOverrides) -> dict:
    """The experiment document `doc` with the overrides `o` (a new document): the flags first,
    then the setting (a reference run is one block whatever --switch-every says), the seed last."""
    doc = copy.deepcopy(doc)
    sim, learner = _params(doc, contract.SIM_NODE.name), _params(doc, contract.LEARNER_NODE.name)
    if o.total_steps is not None:
        learner["total_env_steps"] = o.total_steps
    if o.switch_every is not None:
        sim["switch_every"] = o.switch_every
        if sim.get("blocks"):  # the flag's schedule replaces the file's
            sim["blocks"] = []
    if o.task is not None:
        sim["initial_task"] = o.task
    if o.anchor_lambda is not None:
        _merge(learner, {"anchor": {"lam": float(o.anchor_lambda)}})
    if o.anchor_tau is not None:
        tasks = _config(LearnerConfig, doc, contract.LEARNER_NODE.name, "").anchor.tasks
        tau = float(o.anchor_tau)
        _merge(learner, {"anchor": {"tau": [tau] * len(tasks), "default_tau": tau}})
    for node, params in o.setting.items():
        _merge(_params(doc, node), params)
    if o.seed is not None:
        sim["seed"] = o.seed
        _merge(learner, {"ppo": {"seed": o.seed}})
    return doc


def _config(cls: type, doc: dict, node: str, source: str) -> Any:
    try:
        return from_flat(cls, section_params(doc, node, source))
    except ConfigError as err:
        raise ConfigError(f"{source}: {err}" if source else str(err)) from None


def _run_float_kernels(node: str, asked: str, learner: LearnerConfig) -> str:
    """The float kernels of a run's `node`: the learner's, since one run runs one kind
    (dpa_runtime.float_kernels). The node's own setting may leave them to the run or repeat them."""
    if asked not in (float_kernels.FROM_ENVIRONMENT, learner.float_kernels):
        raise ConfigError(
            f"{node}.float_kernels is {asked!r} but {contract.LEARNER_NODE.name}.float_kernels is "
            f"{learner.float_kernels!r}: every node of a run runs the learner's; set them there"
        )
    return learner.float_kernels


def evaluator_for(config: EvaluatorConfig, sim: SimConfig, learner: LearnerConfig) -> EvaluatorConfig:
    """The evaluator's section with the bodies the sim has (its robot, every task of the experiment, its
    morphology file, episode length and reward shaping against flips) and the learner's float
    kernels, validated."""
    config = dataclasses.replace(
        config, robot=sim.robot, tasks=list(sim.tasks), morphology_file=sim.morphology_file
    )
    config.float_kernels = _run_float_kernels(contract.EVALUATOR_NODE.name, config.float_kernels, learner)
    # The sim's reward shaping, but episodes never cut at a flip: every setting's evaluated
    # returns are whole episodes of the same task (experiment D compares termination with none).
    config.max_episode_steps = sim.max_episode_steps
    config.flip = dataclasses.replace(sim.flip, terminate_on_flip=False)
    config.validate()
    return config


def check_task_input(sim: SimConfig, learner: LearnerConfig) -> None:
    """A policy that sees the task has a slot for each of anchor.tasks: every body the sim
    runs (and the evaluator evaluates) must have one."""
    missing = [t for t in sim.tasks if t not in learner.anchor.tasks]
    if learner.task_input and missing:
        raise ConfigError(
            f"dpa_learner.task_input: the sim's tasks {missing} are not in anchor.tasks "
            f"{list(learner.anchor.tasks)}, so the policy would have no input for them"
        )


@dataclass
class RunPlan:
    """Every node's config for one run, and which of the optional nodes run."""

    sim: SimConfig
    learner: LearnerConfig
    up: UpConfig  # its detector and record say whether those nodes run
    evaluator: EvaluatorConfig  # runs when the learner publishes policies (eval_every > 0)
    detector: DetectorConfig
    recorder: RecorderConfig

    @property
    def follows_detector(self) -> bool:
        return self.learner.task_source == "detector"

    def runs(self, node: NodeInfo) -> bool:
        optional = {
            contract.RECORDER_NODE: self.up.record,
            contract.DETECTOR_NODE: self.up.detector,
            contract.EVALUATOR_NODE: self.learner.eval_every > 0,
        }
        return optional.get(node, True)

    def start_order(self) -> list[NodeInfo]:
        """The nodes that run, the recorder first (it is the last to stop, so it records
        everything), the detector and the evaluator before the learner (listening when its
        first batch or policy goes out), the sim last (its first batch finds everyone)."""
        order = [
            contract.RECORDER_NODE,
            contract.DETECTOR_NODE,
            contract.EVALUATOR_NODE,
            contract.LEARNER_NODE,
            contract.SIM_NODE,
        ]
        return [node for node in order if self.runs(node)]

    def config_of(self, node: NodeInfo) -> Any:
        return {
            contract.SIM_NODE: self.sim,
            contract.LEARNER_NODE: self.learner,
            contract.DETECTOR_NODE: self.detector,
            contract.RECORDER_NODE: self.recorder,
            contract.EVALUATOR_NODE: self.evaluator,
        }[node]

    def placed(
        self,
        learner_dir: Path,
        bag_dir: Path | None = None,
        detector_checkpoint: Path | None = None,
        sim_progress: Path | None = None,
        videos: Path | None = None,
    ) -> RunPlan:
        """The plan writing to these places: the learner's folder (metrics, anchors, checkpoint;
        the evaluator's eval.jsonl beside), the recorder's bag, and the detector's checkpoint
        and the sim's progress file (a node started again goes on from them), the evaluator's
        videos (default: beside its eval.jsonl). The learner holds
        its first batch for the evaluator when one runs: every policy is scored, from the
        first, as in-process."""
        plan = copy.deepcopy(self)
        if sim_progress is not None:
            plan.sim.progress_file = str(sim_progress)
        # The sim's first batch waits for the recorder's match, when one runs.
        plan.sim.wait_for_recorder_s = RECORDER_MATCH_S if plan.runs(contract.RECORDER_NODE) else 0.0
        plan.learner.out_dir = str(learner_dir)
        plan.learner.wait_for_evaluator = plan.runs(contract.EVALUATOR_NODE)
        plan.evaluator.out_dir = str(learner_dir)
        if videos is not None:
            plan.evaluator.video_dir = str(videos)
        if bag_dir is not None:
            plan.recorder.out_dir = str(bag_dir)
        if detector_checkpoint is not None:
            plan.detector.checkpoint_file = str(detector_checkpoint)
        return plan

    def params_doc(self) -> dict:
        """One ROS parameter file for every node that runs: each config whole."""
        return {
            node.name: {"ros__parameters": nest(to_flat(self.config_of(node)))} for node in self.start_order()
        }

    def write_params(self, path: Path) -> None:
        path.write_text(yaml.safe_dump(self.params_doc(), sort_keys=False))


def plan_from_doc(doc: dict, source: str = "") -> RunPlan:
    """The plan of the experiment document `doc` (named `source` in messages), every config
    validated. ConfigError or ValueError with the reason, before anything starts."""
    unknown = sorted(set(doc) - SECTIONS)
    if unknown:
        raise ConfigError(f"{source}: unknown sections {unknown}; known: {sorted(SECTIONS)}")
    sim = _config(SimConfig, doc, contract.SIM_NODE.name, source)
    learner = _config(LearnerConfig, doc, contract.LEARNER_NODE.name, source)
    up = _config(UpConfig, doc, contract.UP_SECTION, source)
    for config in (sim, learner, up):
        config.validate()
    check_task_input(sim, learner)
    evaluator = evaluator_for(
        _config(EvaluatorConfig, doc, contract.EVALUATOR_NODE.name, source), sim, learner
    )
    detector = _config(DetectorConfig, doc, contract.DETECTOR_NODE.name, source)
    detector.validate()
    detector.float_kernels = _run_float_kernels(contract.DETECTOR_NODE.name, detector.float_kernels, learner)
    recorder = _config(RecorderConfig, doc, contract.RECORDER_NODE.name, source)
    recorder.validate()
    if learner.task_source == "detector" and not up.detector:
        raise ConfigError(
            f"{source}: the learner follows a detector (task_source: detector) but dpa_up.detector is false"
        )
    return RunPlan(sim, learner, up, evaluator, detector, recorder)


def read_experiment(path: str | Path | None) -> dict:
    """An experiment file's document ({} for none: every default)."""
    return {} if path is None else read_params_doc(path)


def load_plan(path: str | Path | None, overrides: RunOverrides | None = None) -> RunPlan:
    """The plan of the experiment file `path` (None: every default) with `overrides`."""
    doc = read_experiment(path)
    if overrides is not None:
        doc = override(doc, overrides)
    return plan_from_doc(doc, str(path) if path is not None else "")


def plan_for_training(plan: RunPlan) -> RunPlan:
    """The nodes a `dpa train` needs: no recorder, a detector only for a learner that
    follows one, and no restarts (a failed node fails the run)."""
    up = UpConfig(detector=plan.follows_detector, record=False, analyse=False, max_restarts=0)
    return dataclasses.replace(plan, up=up)


@dataclass
class RunFolders:
    """The layout of a run of all the nodes (`dpa up`, `ros2 launch dpa_bringup dpa.launch.py`):

    OUT/params.yaml   the parameters every node got     OUT/logs/   one log per node (dpa up)
    OUT/learner/      metrics.jsonl, eval.jsonl, anchors/, the learner's checkpoint
    OUT/bag/          the rosbag2 splits                OUT/report/ plots and tables (dpa up)
    OUT/videos/       the evaluator's videos, <task>-<env_steps>.mp4 (with video_every)
    """

    root: Path

    @property
    def params(self) -> Path:
        return self.root / contract.PARAMS_FILE

    @property
    def logs(self) -> Path:
        return self.root / "logs"

    @property
    def learner(self) -> Path:
        return self.root / contract.UP_LEARNER_DIR

    @property
    def bag(self) -> Path:
        return self.root / "bag"

    @property
    def detector_checkpoint(self) -> Path:
        return self.root / "detector_checkpoint.pt"

    @property
    def report(self) -> Path:
        return self.root / "report"

    @property
    def experiment(self) -> Path:
        return self.root / "experiment.yaml"  # the file the run was started with: `--resume` reads it

    @property
    def sim_progress(self) -> Path:
        return self.root / "sim_progress.json"

    @property
    def videos(self) -> Path:
        return self.root / "videos"


def up_plan(experiment: Path, folders: RunFolders) -> RunPlan:
    """The plan of a run of all the nodes from its experiment file, writing into `folders`."""
    plan = load_plan(experiment)
    return plan.placed(
        folders.learner,
        bag_dir=folders.bag,
        detector_checkpoint=folders.detector_checkpoint,
        sim_progress=folders.sim_progress,
        videos=folders.videos,
    )
