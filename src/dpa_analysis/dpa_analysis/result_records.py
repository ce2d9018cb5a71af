"""The published results as records: an experiment, its settings, their metrics over seeds and
their comparisons with the baseline. `results` fills them, `answers`, `results_markdown` and
`plots` read them, and only `results.write_results` turns them into results.json."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from dpa_analysis.continual_metrics import BlockEndAcrossRuns
from dpa_analysis.detection_scoring import LabelScore
from dpa_analysis.over_runs import Estimate
from dpa_msgs_py.task_schedule import TaskSchedule

BASELINE = "lam-0"


@dataclass(frozen=True)
class MetricKind:
    """What a metric is called, which way is better, and how the report writes it."""

    key: str  # the RunEvaluation field (per task), or the key of a setting's `overall`
    title: str
    higher_is_better: bool
    digits: int
    share: bool = False  # a share of episodes or env-steps, in [0, 1]


# Per-task metrics in the tables, in their order.
PER_TASK = (
    MetricKind("forgetting_per_task", "forgetting", False, 0),
    MetricKind("worst_retention_per_task", "worst-case retention", True, 2),
    MetricKind("final", "final return", True, 0),
    MetricKind("forward_transfer", "forward transfer", True, 2),
    MetricKind("flipped_share_while_trained", "evaluated flip share while trained", False, 3, share=True),
)
# Whole-setting metrics, compared with the baseline too.
OVERALL = (
    MetricKind("average_performance", "average performance", True, 0),
    MetricKind("train_flip_share", "training flip share", False, 3, share=True),
    MetricKind("final_flip_share", "evaluated flip share", False, 3, share=True),
)
KINDS = {kind.key: kind for kind in (*PER_TASK, *OVERALL)}


@dataclass
class Metric:
    """One metric of a setting over its seeds; once compared, its difference from the baseline."""

    estimate: Estimate | None  # None: no run has a value
    vs_baseline: Estimate | None = None  # mean - the baseline's mean, with the CI of Welch's t
    verdict: str | None = None  # over_runs.verdict's; None: not compared

    @property
    def compared(self) -> bool:
        return self.verdict is not None


@dataclass
class LabelSummary:
    """How the task labels of a setting's runs that followed a detector fared: summed, and per run."""

    switches: int
    false_alarms: int
    returns: int
    returns_relabelled: int
    new_bodies: int
    new_bodies_new_label: int
    detected: int
    delay_median: float | None  # env-steps
    delay_max: int | None
    per_run: list[tuple[int, LabelScore]]  # (seed, its score)


@dataclass
class SettingResult:
    seeds: list[int]
    anchor: dict[str, float | str]  # its first run's anchor.* parameters, "anchor." left off
    warm_starts: list[int]  # per run, in the order of the seeds
    per_task: dict[str, dict[str, Metric]]  # PER_TASK key -> task -> metric
    overall: dict[str, Metric]  # OVERALL key -> metric
    task_means: dict[str, Estimate | None]  # continual_metrics.TASK_MEANS metric -> over the seeds
    curves: dict[str, list[tuple[int, Estimate]]]  # task -> (env-step, p_i over the seeds)
    labels: LabelSummary | None = None  # runs that followed a detector's labels
    # per block, in order, every task's return at its end over the seeds
    block_ends: list[BlockEndAcrossRuns] = field(default_factory=list)


# With this many tasks or more, the report has every task's return at every block's end: with
# two, the forgetting columns say the same.
BLOCK_ENDS_FROM_TASKS = 3


@dataclass
class Protocol:
    tasks: list[str]
    initial_task: str
    switch_every: int  # 0: no switch, unless explicit_blocks
    total_env_steps: int
    num_envs: int
    eval_every: int
    blocks: int  # in a run
    explicit_blocks: list[str] = field(default_factory=list)  # the sim's `blocks` (TASK:ENV_STEPS)

    @property
    def schedule(self) -> TaskSchedule:
        return TaskSchedule.of(self.tasks, self.initial_task, self.switch_every, self.explicit_blocks)

    @property
    def switches(self) -> bool:
        return self.schedule.switches

    @property
    def shows_block_ends(self) -> bool:
        return self.switches and len(self.tasks) >= BLOCK_ENDS_FROM_TASKS


@dataclass
class RecheckCells:
    """The cells whose rerun (`dpa recheck`) on one machine gave their archived evaluations, and not."""

    same: list[str] = field(default_factory=list)
    different: list[str] = field(default_factory=list)


@dataclass
class ExperimentResult:
    folder: str
    protocol: Protocol
    commits: list[str]
    machines: dict[str, int]  # machine -> runs on it (run_status.machines)
    runs_without_machine: int
    rechecks: dict[str, RecheckCells]  # by machine
    float_kernels: dict[str, int]  # float kernels -> runs
    wall_hours: float
    references: dict[str, list[int]]  # `ref-<task>` setting -> its seeds
    settings: dict[str, SettingResult]  # the baseline's setting first
    not_run: dict[str, list[int]] | None = None  # the grid's cells without a finished run; None: no grid
    baseline: str = BASELINE  # a setting of this experiment, or "EXPERIMENT/SETTING" of another
    baseline_seeds: list[int] | None = None  # None: the baseline has no finished run


@dataclass
class ExperimentSpec:
    name: str  # e.g. "A": the README's section, the figure's file name
    folder: Path  # the sweep's OUT
    config: str = ""  # the experiment file the sweep ran (for the protocol and the commands)
    baseline: str = BASELINE  # a setting of this experiment, or "EXPERIMENT/SETTING" of another
    planned: dict[str, list[int]] | None = None  # the experiment file's grid: setting -> seeds
    choose: bool = True  # whether the answers take a setting (False: a control experiment)
