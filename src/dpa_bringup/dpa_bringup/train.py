"""`dpa train`: a continual-learning run from a run plan, in-process or through the ROS nodes.

In-process (`train_in_process`), the sim, the learner and the evaluator are the very cores
the nodes run, called in turn (`dpa_bringup.in_process`); through ROS (`train_with_ros`) they
run as the nodes, each a process. Either way one JSON object per PPO update goes to
DIR/metrics.jsonl, one per evaluated task of a policy to DIR/eval.jsonl (with `eval_every` >
0), and the numbers are the same. This module imports neither torch nor MuJoCo: a run that is
refused (its folder, its resume) is refused before they load.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from dpa_bringup.node_group import NodeDied, NodeGroup, start_plan
from dpa_bringup.progress_line import print_progress
from dpa_bringup.run_folder import RunRefused, nothing_to_do
from dpa_bringup.run_lock import run_holding
from dpa_bringup.run_plan import RunPlan, plan_for_training
from dpa_msgs_py import contract
from dpa_msgs_py.record_log import MetricsFollower
from dpa_runtime import float_kernels


def _refused(reason: object) -> int:
    print(f"dpa train: {reason}", file=sys.stderr)
    return 2


def train_with_ros(plan: RunPlan, out: Path, progress: bool = True, timeout_s: float | None = None) -> int:
    """The same run through the nodes a training needs (`plan_for_training`: sim_node,
    learner_node, evaluator_node when the learner publishes policies, detector_node when it
    follows one), each a process, on a domain of their own; metrics.jsonl and eval.jsonl in
    `out`, as in-process. The run holds `out`'s lock (`run_lock`) while it runs."""
    return run_holding(out, "dpa train", lambda: _train_with_ros(plan, out, progress, timeout_s))


def _train_with_ros(plan: RunPlan, out: Path, progress: bool, timeout_s: float | None) -> int:
    try:
        float_kernels.use(plan.learner.float_kernels)  # the nodes inherit it
    except float_kernels.FloatKernelsError as err:
        print(f"dpa train: {err}", file=sys.stderr)
        return 2
    out.mkdir(parents=True, exist_ok=True)
    params = out / contract.PARAMS_FILE
    plan = plan_for_training(plan).placed(out)
    plan.write_params(params)
    metrics = out / contract.METRICS_FILE
    for stale in (metrics, out / contract.EVAL_FILE):
        stale.unlink(missing_ok=True)
    follower = MetricsFollower(metrics)
    t0 = time.monotonic()

    def show_progress() -> None:
        for row in follower.new_rows():
            if progress:
                print_progress(row, plan.learner.total_env_steps)

    with NodeGroup(out) as nodes:
        learner = start_plan(nodes, plan, params)[contract.LEARNER_NODE]
        try:
            nodes.wait(learner, show_progress, timeout_s)
        except (NodeDied, TimeoutError) as err:
            print(f"\ndpa train: {err}", file=sys.stderr)
            return 1
    if progress:
        print(file=sys.stderr)
    print(
        f"dpa train --ros: done in {time.monotonic() - t0:.0f} s on ROS domain {nodes.domain_id}; "
        f"metrics in {metrics}, node logs in {out}",
        file=sys.stdout if progress else sys.stderr,
    )
    return 0


def train_in_process(
    plan: RunPlan, out: Path, progress: bool = True, resume: bool = False, record_stream: Path | None = None
) -> int:
    """The plan's run with its cores called in turn, in this process: the sim, the learner,
    the evaluator (with `eval_every` > 0) and the detector a `task_source: detector` learner
    follows. With `resume`, an interrupted run in `out` goes on from its last checkpoint
    (taken at the first update `checkpoint_every_s` after the one before) with the numbers it
    would have had. With `record_stream`, a new folder, every batch the learner (and a
    detector) reads is saved there too (`dpa_detector.recorded_stream`), from the run's start:
    not with `resume`. The run holds `out`'s lock (`run_lock`) while it runs."""
    if record_stream is not None and resume:
        raise ValueError(
            "a stream is recorded from a run's start: record_stream and resume exclude each other"
        )
    return run_holding(
        out, "dpa train", lambda: _train_in_process(plan, out, progress, resume, record_stream)
    )


def _train_in_process(
    plan: RunPlan, out: Path, progress: bool, resume: bool, record_stream: Path | None
) -> int:
    if (code := nothing_to_do(out, plan.sim, plan.learner, resume)) is not None:
        return code
    try:
        float_kernels.use(plan.learner.float_kernels)  # before torch makes its choice
    except float_kernels.FloatKernelsError as err:
        return _refused(err)
    from dpa_bringup.in_process import run_in_process  # torch, MuJoCo

    try:
        return run_in_process(plan, out, progress, resume, record_stream)
    except RunRefused as err:
        return _refused(err)
