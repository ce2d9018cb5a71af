"""`dpa train`: a continual-learning run from a config, in-process or through the ROS nodes.

The sim (SimSession) and the learner (ContinualLearner) are the very cores the nodes run;
in-process they are simply called in turn. One JSON object per PPO update goes to
DIR/metrics.jsonl; a progress line goes to stderr.
"""

from __future__ import annotations

import json
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import yaml

from dpa_bringup.node_group import NodeDied, NodeGroup
from dpa_bringup.node_process import ros_args
from dpa_learner.config import LearnerConfig
from dpa_learner.continual_learner import ContinualLearner
from dpa_learner.detected_task import DetectedTask
from dpa_learner.metrics_log import METRICS_FILE, MetricsFollower, MetricsLog
from dpa_msgs_py.params import from_flat, load_params, nest, to_flat
from dpa_msgs_py.records import StepBatch
from dpa_sim.config import SimConfig
from dpa_sim.sim_session import SimSession

if TYPE_CHECKING:  # dpa_detector (torch, scikit-learn) is imported only by runs that use it
    from dpa_detector.config import DetectorConfig


@dataclass
class TrainOverrides:
    """The command line's overrides of the config file (None: keep the file's value)."""

    seed: int | None = None
    total_steps: int | None = None
    switch_every: int | None = None
    anchor_lambda: float | None = None
    anchor_tau: float | None = None


def load_run_config(path: str | Path | None, o: TrainOverrides) -> tuple[SimConfig, LearnerConfig]:
    sim = load_params(SimConfig, path, "dpa_sim")
    learner = load_params(LearnerConfig, path, "dpa_learner")
    sim_over: dict = {}
    learner_over: dict = {}
    if o.seed is not None:
        sim_over["seed"] = o.seed
        learner_over["ppo.seed"] = o.seed
    if o.total_steps is not None:
        learner_over["total_env_steps"] = o.total_steps
    if o.switch_every is not None:
        sim_over["switch_every"] = o.switch_every
    if o.anchor_lambda is not None:
        learner_over["anchor.lam"] = o.anchor_lambda
    if o.anchor_tau is not None:
        learner_over["anchor.tau"] = [o.anchor_tau] * len(learner.anchor.tasks)
        learner_over["anchor.default_tau"] = o.anchor_tau
    sim = from_flat(SimConfig, sim_over, base=sim)
    learner = from_flat(LearnerConfig, learner_over, base=learner)
    sim.validate()
    learner.validate()
    return sim, learner


def print_progress(row: dict, total_steps: int) -> None:
    bar = "#" * int(30 * row["env_steps"] / total_steps)

    def fmt(key: str, spec: str) -> str:
        return "n/a" if row.get(key) is None else format(row[key], spec)

    print(f"\r[{bar:<30}] {row['env_steps']:>9}/{total_steps} {row['task']:>8} "
          f"return {fmt('episode_return_mean', '8.1f')} lambda {fmt('lambda', '.2f')} "
          f"kl {fmt('kl_anchor', '.4f')} {fmt('env_steps_per_s', '7.0f')} steps/s", end="", file=sys.stderr, flush=True)


class MetricsWriter(MetricsLog):
    """metrics.jsonl, plus the progress line."""

    def __init__(self, path: Path, total_steps: int, progress: bool = True) -> None:
        super().__init__(path)
        self.total_steps = total_steps
        self.progress = progress

    def __call__(self, row: dict) -> None:
        self.write(row)
        if self.progress:
            print_progress(row, self.total_steps)

    def close(self) -> None:
        super().close()
        if self.progress:
            print(file=sys.stderr)


def write_params_file(path: Path, sim_cfg: SimConfig, learner_cfg: LearnerConfig, out: Path,
                      detector_cfg: DetectorConfig | None = None) -> None:
    """One ROS parameter file for the nodes of a `--ros` run."""
    learner = nest(to_flat(learner_cfg)) | {"out_dir": str(out)}
    doc = {"dpa_sim": {"ros__parameters": nest(to_flat(sim_cfg))},
           "dpa_learner": {"ros__parameters": learner}}
    if detector_cfg is not None:
        doc["dpa_detector"] = {"ros__parameters": nest(to_flat(detector_cfg))}
    path.write_text(yaml.safe_dump(doc, sort_keys=False))


def train_with_ros(sim_cfg: SimConfig, learner_cfg: LearnerConfig, out: Path, progress: bool = True,
                   timeout_s: float | None = None, detector_cfg: DetectorConfig | None = None) -> int:
    """The same run through sim_node and learner_node (and detector_node, configured by
    `detector_cfg`, when the learner follows a detector), each a process, on a domain of their own."""
    out.mkdir(parents=True, exist_ok=True)
    params = out / "params.yaml"
    follows_detector = learner_cfg.task_source == "detector"
    write_params_file(params, sim_cfg, learner_cfg, out, detector_cfg if follows_detector else None)
    metrics = out / METRICS_FILE
    metrics.unlink(missing_ok=True)
    follower = MetricsFollower(metrics)
    args = ros_args(params_file=params)
    t0 = time.monotonic()

    def show_progress() -> None:
        for row in follower.new_rows():
            if progress:
                print_progress(row, learner_cfg.total_env_steps)

    with NodeGroup(out) as nodes:
        if follows_detector:
            nodes.start("detector_node", "dpa_detector.detector_node", args)
        nodes.start("sim_node", "dpa_sim.sim_node", args)
        learner = nodes.start("learner_node", "dpa_learner.learner_node", args)
        try:
            nodes.wait(learner, show_progress, timeout_s)
        except (NodeDied, TimeoutError) as err:
            print(f"\ndpa train: {err}", file=sys.stderr)
            return 1
    if progress:
        print(file=sys.stderr)
    print(f"dpa train --ros: done in {time.monotonic() - t0:.0f} s on ROS domain {nodes.domain_id}; metrics in {metrics}, "
          f"node logs in {out}", file=sys.stdout if progress else sys.stderr)
    return 0


def _task_labeller(learner_cfg: LearnerConfig, detector_cfg: DetectorConfig | None = None
                   ) -> Callable[[StepBatch], StepBatch]:
    """Oracle: batches as the sim labels them. Detector: the detector runs on every batch
    first and the batch gets its label, as detector_node and learner_node do over DDS."""
    if learner_cfg.task_source == "oracle":
        return lambda batch: batch
    from dpa_detector.config import DetectorConfig
    from dpa_detector.detection_session import make_detector

    detector = make_detector(learner_cfg.detector_method, detector_cfg or DetectorConfig())
    detected = DetectedTask(learner_cfg.detector_method)

    def relabel(batch: StepBatch) -> StepBatch:
        for change in detector.observe(batch):
            detected.on_change(change)
        return detected.relabel(batch)

    return relabel


def train_in_process(sim_cfg: SimConfig, learner_cfg: LearnerConfig, out: Path, progress: bool = True,
                     detector_cfg: DetectorConfig | None = None) -> int:
    """`detector_cfg` configures the detector a `task_source: detector` run follows (default: its defaults)."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "config.json").write_text(json.dumps({"dpa_sim": to_flat(sim_cfg), "dpa_learner": to_flat(learner_cfg)}, indent=2))
    writer = MetricsWriter(out / METRICS_FILE, learner_cfg.total_env_steps, progress)
    session = SimSession(sim_cfg)
    learner = ContinualLearner(learner_cfg, sim_cfg.num_envs, out / learner_cfg.anchor.store_dir, on_metrics=writer)
    task_of = _task_labeller(learner_cfg, detector_cfg)
    batch = session.current.batch
    t0 = time.monotonic()
    try:
        while not learner.done:
            batch = session.step(learner.on_batch(task_of(batch))).batch
    finally:
        writer.close()
    print(f"dpa train: {learner.env_steps} env-steps, {learner.updates} updates in {time.monotonic() - t0:.0f} s; "
          f"metrics in {out / METRICS_FILE}, anchors in {learner.store.folder}",
          file=sys.stdout if progress else sys.stderr)  # quiet runs (benchmarks) keep stdout for JSON
    return 0
