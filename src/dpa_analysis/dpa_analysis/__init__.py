"""Offline analysis of recorded DPA runs: only bag files, no ROS graph.

    from dpa_analysis import analyse_bags, write_report
    analysis = analyse_bags(["runs/a/bag", "runs/b/bag"])   # one Analysis of two runs
    write_report(analysis, "runs/compare")                  # returns.png, flips.png, summary.md/json

Modules by layer: `bag_reading` (rosbag2 files -> RunData), `metrics` and `continual_metrics`
(a run's metrics: RunData -> Analysis), `over_runs` (a metric over runs: spread, bootstrap CI,
difference and verdict), `formatting` (how numbers are written), `report` (Analysis -> Markdown,
JSON, files), `plots` (the figures), `detection_scoring` (events against true switches, shared
with the detectors' scoreboard). The published results of sweeps: `results` (run folders ->
`result_records`, compared; results.json), `answers` and `results_markdown` (the README).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from dpa_analysis.bag_reading import NotABag, RunData, read_reference, read_run
from dpa_analysis.continual_metrics import Curve, curves
from dpa_analysis.metrics import DEFAULT_WINDOW, Analysis, analyse
from dpa_analysis.report import ReportFiles, write_report

__all__ = [
    "Analysis",
    "NotABag",
    "ReportFiles",
    "RunData",
    "analyse_bags",
    "reference_curves",
    "run_names",
    "write_report",
]


def run_names(paths: Sequence[Path]) -> list[str]:
    """Each run is named after its folder; equal names get #1, #2, ..."""
    names = [Path(p).resolve().name for p in paths]
    return [f"{n}#{i + 1}" if names.count(n) > 1 else n for i, n in enumerate(names)]


def reference_curves(paths: Sequence[str | Path]) -> dict[str, Curve]:
    """p_i(t) of single-task reference runs, by the task each trained (several of one task are
    averaged at the env-steps they share). Raises ValueError for a run that trained several."""
    by_task: dict[str, list[Curve]] = {}
    for path in paths:
        evaluations = read_reference(path)
        trained = {e.trained_task for e in evaluations}
        if len(trained) != 1:
            raise ValueError(
                f"{path}: a reference run trains one task; its evaluations name {sorted(trained)}"
            )
        (task,) = trained
        by_task.setdefault(task, []).append(curves(evaluations).get(task, []))
    out = {}
    for task, runs in by_task.items():
        common = sorted(set.intersection(*(set(t for t, _ in c) for c in runs)))
        out[task] = [(t, sum(dict(c)[t] for c in runs) / len(runs)) for t in common]
    return out


def analyse_bags(
    paths: Sequence[str | Path],
    window: int = DEFAULT_WINDOW,
    names: Sequence[str] | None = None,
    references: Sequence[str | Path] = (),
) -> Analysis:
    """Read every BAG (one run each) and analyse them together; raises NotABag for a bad path.
    `references`: single-task runs (`dpa train --switch-every 0` folders, or bags) for the
    forward transfer."""
    if window < 1:
        raise ValueError(f"window must be >= 1, got {window}")
    paths = [Path(p) for p in paths]
    names = list(names) if names is not None else run_names(paths)
    refs = reference_curves(references) if references else None
    return analyse([read_run(p, n) for p, n in zip(paths, names)], window, refs)
