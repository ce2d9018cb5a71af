"""Continual-learning metrics from the evaluations (/dpa/eval): every task measured all along.

p_i(t) is the evaluated return of task i over training env-steps t: the deterministic
policy's mean unshaped return over the evaluation episodes (Gymnasium's HalfCheetah return).
Block k of the run (ground truth from the episodes, see `metrics`) owns the evaluations with
s_k < t <= s_(k+1) (the last block: every t > s_k; block 0 from t = 0); "p_i at the end of a
block" is its last evaluation. With alternating tasks (Continual World's definitions applied
at every return, with any number of tasks):

* **returns at block ends**: every task's p_i at the end of every block, a row per block in
  order (with N tasks in turn, its first N rows are the N x N matrix of Continual World's
  "performance on task j after training task i").
* **forgetting** of task i, for every block b that trains another task after a block of i:
  F = p_i(end of the last block of i before b) - p_i(end of b); positive is forgotten,
  negative is backward transfer. Its **worst case** uses the lowest p_i during b instead.
* **retention** = p_i(end of b) / p_i(end of that block of i), and its worst case with the
  lowest p_i during b (None when the denominator is not > 0).
* **average performance** = the mean over tasks of p_i at the last evaluation of the run.
* **forward transfer** of task i (Continual World's AUC formula) over the first block of i,
  against a single-task reference run of i (`dpa train --switch-every 0` on i): with
  p~ = p_i / p_ref(end), the reference's return at the end of the same span of env-steps,
  AUC = the trapezoid mean of p~ over the span (t measured from the block's start), and
  FT_i = (AUC - AUC_ref) / (1 - AUC_ref) (None without a reference, or when p_ref(end) <= 0
  or AUC_ref = 1). 0: no transfer; > 0: the continual run learned i faster.
* **flip share while trained** of task i: the mean flipped share of i's evaluations during
  the blocks that train i (does the policy learn i upside down?); `flipped_share` is the
  mean over all of i's evaluations.
* **task means** of a run: its forgetting and its forward transfer averaged over the tasks
  that have one (Continual World's table of methods gives them so).
* **across runs**: the mean and a 95 % bootstrap CI over runs (`over_runs.estimate`).
"""

from __future__ import annotations

import statistics
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from dpa_analysis.over_runs import Estimate, estimate, mean
from dpa_msgs_py.records import EvalResult

Curve = list[tuple[int, float]]  # (training env-steps, p_i)


def curves(evaluations: Sequence[EvalResult]) -> dict[str, Curve]:
    """p_i(t) per task: deterministic evaluations only, in env-step order (repeats dropped)."""
    out: dict[str, dict[int, float]] = {}
    for e in evaluations:
        if e.deterministic:
            out.setdefault(e.task, {})[e.env_steps] = e.unshaped_return_mean
    return {task: sorted(points.items()) for task, points in out.items()}


@dataclass
class TaskForgetting:
    """Task i while block `block` trained another task, after block `since` of i."""

    task: str
    block: int
    trained: str  # the task block `block` trained
    since: int  # the last block of `task` before it
    before: float  # p_i at the end of block `since`
    after: float  # p_i at the end of block `block`
    lowest: float  # the lowest p_i during block `block`
    forgetting: float  # before - after
    worst_forgetting: float  # before - lowest
    retention: float | None  # after / before
    worst_retention: float | None  # lowest / before


@dataclass
class BlockEnd:
    """Every task's p_i at the end of block `block` of a run (tasks without an evaluation in
    the block left out)."""

    block: int
    trained: str  # the task the block trained
    returns: dict[str, float]


@dataclass
class RunEvaluation:
    name: str
    evaluations: int  # evaluated policies (deterministic)
    curves: dict[str, Curve]
    final: dict[str, float]  # p_i at the last evaluation
    flipped_share: dict[str, float]  # mean over the deterministic evaluations of each task
    flipped_share_while_trained: dict[str, float]  # ... of each task, during the blocks that train it
    average_performance: float | None
    block_ends: list[BlockEnd]
    forgetting: list[TaskForgetting]
    forgetting_per_task: dict[str, float]  # means over the task's entries of `forgetting`
    worst_forgetting_per_task: dict[str, float]
    retention_per_task: dict[str, float]
    worst_retention_per_task: dict[str, float]
    forward_transfer: dict[str, float | None]


def _owner(t: int, starts: Sequence[int]) -> int:
    """The block an evaluation at env-step t belongs to (see the module docstring)."""
    k = 0
    for i, s in enumerate(starts):
        if i == 0 or t > s:
            k = i
    return k


def _ratio(a: float, b: float) -> float | None:
    return a / b if b > 0 else None


def auc(curve: Curve, start: int, span: int, scale: float) -> float | None:
    """The trapezoid mean of p / scale over [start, start + span] (points inside it only)."""
    points = [((t - start) / span, p / scale) for t, p in curve if start < t <= start + span]
    if not points:
        return None
    if len(points) == 1:
        return points[0][1]
    x, y = np.array(points).T
    return float(np.trapezoid(y, x) / (x[-1] - x[0])) if x[-1] > x[0] else float(y.mean())


def forward_transfer(curve: Curve, start: int, span: int, reference: Curve | None) -> float | None:
    if not reference or span <= 0:
        return None
    ref_points = [p for t, p in reference if t <= span]
    if not ref_points or ref_points[-1] <= 0:
        return None
    scale = ref_points[-1]
    mine, ref = auc(curve, start, span, scale), auc(reference, 0, span, scale)
    if mine is None or ref is None or ref >= 1.0:
        return None
    return (mine - ref) / (1.0 - ref)


def _by_block(
    per_task: dict[str, Curve], blocks: Sequence[tuple[str, int]]
) -> dict[tuple[str, int], list[float]]:
    """(task, block) -> p_task of the evaluations the block owns, in env-step order."""
    starts = [s for _, s in blocks]
    by_block: dict[tuple[str, int], list[float]] = {}
    for task, curve in per_task.items():
        for t, p in curve:
            by_block.setdefault((task, _owner(t, starts)), []).append(p)
    return by_block


def block_ends(per_task: dict[str, Curve], blocks: Sequence[tuple[str, int]]) -> list[BlockEnd]:
    """Every block's row: each task's p_i at the block's last evaluation of it."""
    by_block = _by_block(per_task, blocks)
    return [
        BlockEnd(b, trained, {task: by_block[(task, b)][-1] for task in per_task if (task, b) in by_block})
        for b, (trained, _) in enumerate(blocks)
    ]


def task_forgetting(per_task: dict[str, Curve], blocks: Sequence[tuple[str, int]]) -> list[TaskForgetting]:
    """Every (task, block) where block b trains another task after a block of the task."""
    by_block = _by_block(per_task, blocks)
    end = {key: values[-1] for key, values in by_block.items()}
    lowest = {key: min(values) for key, values in by_block.items()}
    entries = []
    for b, (trained, _) in enumerate(blocks):
        for task in per_task:
            since = next((k for k in range(b - 1, -1, -1) if blocks[k][0] == task), None)
            if task == trained or since is None or (task, since) not in end or (task, b) not in end:
                continue
            before, after, low = end[(task, since)], end[(task, b)], lowest[(task, b)]
            entries.append(
                TaskForgetting(
                    task,
                    b,
                    trained,
                    since,
                    before,
                    after,
                    low,
                    before - after,
                    before - low,
                    _ratio(after, before),
                    _ratio(low, before),
                )
            )
    return entries


def _transfer(
    per_task: dict[str, Curve], blocks: Sequence[tuple[str, int]], references: dict[str, Curve]
) -> dict[str, float | None]:
    """Each task's forward transfer over its first block (None: no such block, or no reference)."""
    starts = [s for _, s in blocks]
    transfer = {}
    for task, curve in per_task.items():
        first = next((k for k, (t, _) in enumerate(blocks) if t == task), None)
        if first is None:
            transfer[task] = None
            continue
        span_end = starts[first + 1] if first + 1 < len(starts) else (curve[-1][0] if curve else 0)
        span = span_end - starts[first]
        transfer[task] = forward_transfer(curve, starts[first], span, references.get(task))
    return transfer


def _flip_shares(
    evaluations: Sequence[EvalResult], tasks: Sequence[str], blocks: Sequence[tuple[str, int]]
) -> tuple[dict[str, float], dict[str, float]]:
    """Per task, the mean flipped share of its evaluations, and of those during its own blocks."""
    starts = [s for _, s in blocks]
    flipped, flipped_while_trained = {}, {}
    for task in tasks:
        shares = [(e.flipped_share, e.env_steps) for e in evaluations if e.deterministic and e.task == task]
        flipped[task] = float(statistics.fmean(share for share, _ in shares))
        trained = [share for share, t in shares if blocks and blocks[_owner(t, starts)][0] == task]
        if trained:
            flipped_while_trained[task] = float(statistics.fmean(trained))
    return flipped, flipped_while_trained


def evaluate_run(
    name: str,
    evaluations: Sequence[EvalResult],
    blocks: Sequence[tuple[str, int]],
    references: dict[str, Curve] | None = None,
) -> RunEvaluation:
    """`blocks`: (task, start env-step) of the run's ground-truth blocks, in order."""
    per_task = curves(evaluations)
    entries = task_forgetting(per_task, blocks)

    def per(attr: str) -> dict[str, float]:
        return {
            t: m
            for t in per_task
            if (m := mean([getattr(e, attr) for e in entries if e.task == t])) is not None
        }

    final = {task: curve[-1][1] for task, curve in per_task.items() if curve}
    flipped, flipped_while_trained = _flip_shares(evaluations, list(per_task), blocks)
    return RunEvaluation(
        name=name,
        evaluations=len({e.eval_index for e in evaluations if e.deterministic}),
        curves=per_task,
        final=final,
        flipped_share=flipped,
        flipped_share_while_trained=flipped_while_trained,
        average_performance=mean(list(final.values())),
        block_ends=block_ends(per_task, blocks),
        forgetting=entries,
        forgetting_per_task=per("forgetting"),
        worst_forgetting_per_task=per("worst_forgetting"),
        retention_per_task=per("retention"),
        worst_retention_per_task=per("worst_retention"),
        forward_transfer=_transfer(per_task, blocks, references or {}),
    )


PER_TASK_METRICS = (
    "final",
    "forgetting_per_task",
    "worst_forgetting_per_task",
    "retention_per_task",
    "worst_retention_per_task",
    "forward_transfer",
    "flipped_share",
    "flipped_share_while_trained",
)


@dataclass
class BlockEndAcrossRuns:
    """Every task's p_i at the end of block `block`, over the runs (mean and bootstrap CI)."""

    block: int
    trained: str
    returns: dict[str, Estimate]


# The per-task metrics that also have a task mean (see the module docstring).
TASK_MEANS = ("forgetting_per_task", "forward_transfer")


def task_mean(run: RunEvaluation, metric: str) -> float | None:
    """The mean of `metric` over the run's tasks that have a value; None when none has."""
    return mean(getattr(run, metric).values())


@dataclass
class EvaluationAcrossRuns:
    runs: list[str]
    per_task: dict[str, dict[str, Estimate]]  # metric -> task -> estimate
    task_means: dict[str, Estimate | None]  # TASK_MEANS metric -> the runs' task means
    average_performance: Estimate | None
    curves: dict[str, list[tuple[int, Estimate]]]  # task -> per env-step the runs have in common
    block_ends: list[BlockEndAcrossRuns]  # the blocks every run has, trained on the same task


def block_ends_across_runs(runs: Sequence[RunEvaluation]) -> list[BlockEndAcrossRuns]:
    """The runs' block-end rows, block by block, as far as every run has the block and trains
    the same task in it."""
    rows = []
    for ends in zip(*(r.block_ends for r in runs)):
        if len({e.trained for e in ends}) > 1:
            break
        tasks = dict.fromkeys(t for e in ends for t in e.returns)
        returns = {t: estimate([e.returns.get(t) for e in ends]) for t in tasks}
        rows.append(BlockEndAcrossRuns(ends[0].block, ends[0].trained, returns))
    return rows


def across_runs(runs: Sequence[RunEvaluation]) -> EvaluationAcrossRuns:
    tasks = list(dict.fromkeys(t for r in runs for t in r.curves))
    per_task = {
        m: {t: e for t in tasks if (e := estimate([getattr(r, m).get(t) for r in runs])) is not None}
        for m in PER_TASK_METRICS
    }
    bands: dict[str, list[tuple[int, Estimate]]] = {}
    for task in tasks:
        points: dict[int, list[float]] = {}
        for r in runs:
            for t, p in r.curves.get(task, []):
                points.setdefault(t, []).append(p)
        bands[task] = [(t, estimate(ps)) for t, ps in sorted(points.items()) if len(ps) == len(runs)]
    return EvaluationAcrossRuns(
        [r.name for r in runs],
        per_task,
        {m: estimate([task_mean(r, m) for r in runs]) for m in TASK_MEANS},
        estimate([r.average_performance for r in runs]),
        bands,
        block_ends_across_runs(runs),
    )
