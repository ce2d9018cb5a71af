"""The metrics of recorded runs: task blocks, returns, forgetting, detection, flips; their
spread across runs (`over_runs.spread`), and the evaluation's (`continual_metrics`).

Definitions (also written into summary.md)

* **Task blocks** (ground truth) come from the episode summaries: episodes in order of the
  env-step count at which they ended, split wherever their `task` changes. The sim cuts every
  episode at a switch, so the last episode of a block ends exactly at the switch env-step:
  block k > 0 starts there (`start_env_steps` = switch point), block 0 at the start of its
  earliest episode (env_steps - length * number of envs, lockstep), and a block ends at its
  last episode. /dpa/task is read as a cross-check: a warning says when its sequence of
  tasks differs from the blocks'.
* **Return** is the unshaped episode return (Gymnasium's HalfCheetah return, run + ctrl).
  Per block: the mean over its first W episodes (just after the switch into it) and over its
  last W (just before the switch out of it), W = --window (default 10); fewer when the block
  is shorter. Only complete episodes count: an episode that did not terminate and is shorter
  than the run's longest one was cut by a switch (or a reset), and its partial return would
  drag the "before" mean down; it is counted in `cut_episodes` and left out of every return
  mean (and of the plotted rolling mean). Episodes are ordered by env-step, then env id, so
  with N envs the first W of a block are its first W / N batches.
* **Forgetting** (Continual World's F_i = p_i(end of task i) - p_i(end of training), made
  for alternating tasks without evaluation on the task not being trained): for every block b
  that returns to a task i seen before, F = (mean return over the last W episodes of the
  previous block of task i) - (mean return over the first W episodes of block b), i.e. what
  was lost while training on the other task; averaged per task over its returns. Positive is
  forgetting, negative is backward transfer.
* **Detection** per method (the status name on /dpa/task_change): switch point k is s_k (the
  start of block k, k >= 1). An event at env-step e belongs to switch k when
  s_k < e <= s_{k+1} (s_{K} = infinity after the last switch; an event at s_{k+1} itself was
  fired by the last batch stepped on the old body). The first event of the method in that
  window detects switch k with delay e - s_k; every other event of that method (further ones
  in a window, and all before the first switch) is a false alarm. Recall = detected / switches.
* **Flips**: flipped episodes / episodes (an episode with any step on head or back), and flip
  events (kind "flip", recoveries not counted) per 1M env-steps of the run (its blocks' span).
"""

from __future__ import annotations

import statistics
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import dpa_analysis.continual_metrics as continual_metrics
from dpa_analysis.bag_reading import RunData
from dpa_analysis.continual_metrics import EvaluationAcrossRuns, RunEvaluation
from dpa_analysis.detection_scoring import match_switches
from dpa_analysis.over_runs import Spread, mean, spread
from dpa_msgs_py import contract
from dpa_msgs_py.records import FLIP, EpisodeSummary, UpdateStats

DEFAULT_WINDOW = 10  # episodes at the start / end of a block that give "before" and "after"

# --- summary records ----------------------------------------------------------------------


@dataclass
class Block:
    """One ground-truth task block of a run."""

    index: int
    task: str
    start_env_steps: int  # the switch point into it (block 0: start of its first episode)
    end_env_steps: int  # where its last episode ended (the next switch point)
    episodes: int
    cut_episodes: int  # cut short by a switch or reset: left out of the return means
    return_mean: float | None  # complete episodes only (None: the block has none)
    return_first_mean: float | None  # first W complete episodes: just after the switch into the block
    return_last_mean: float | None  # last W complete episodes: just before the switch out of it
    window_first: int  # episodes those two means used (W, or fewer in a short block)
    window_last: int
    flipped_episodes: int
    flipped_share: float
    kl_anchor_mean: float | None  # PPO updates inside the block (None without /dpa/learner/stats)
    lambda_mean: float | None


@dataclass
class Forgetting:
    """One return to a task: what its return lost while the other task was trained."""

    task: str
    block: int
    previous_block: int
    before: float  # last-W mean at the end of the previous block of the task
    after: float  # first-W mean at the start of this block
    forgetting: float  # before - after


@dataclass
class Detection:
    """One detector method against the ground-truth switch points."""

    method: str
    events: int
    switches: int
    detected: int
    recall: float | None  # None when the run has no switch
    delays: list[int | None]  # per switch, env-steps (None: missed)
    median_delay: float | None
    max_delay: int | None
    false_alarms: int
    false_alarm_env_steps: list[int]


@dataclass
class FlipRate:
    episodes: int
    flipped_episodes: int
    flipped_share: float | None
    flip_events: int
    recoveries: int
    env_steps: int  # the span of the run's blocks
    flips_per_million_steps: float | None


@dataclass
class RunSummary:
    name: str
    source: str
    parts_read: list[str]
    messages: int
    repeats_dropped: int  # latched messages the recorder wrote again at a split's start
    num_envs: int
    episodes: int
    switch_points: list[int]
    blocks: list[Block]
    forgetting: list[Forgetting]
    forgetting_per_task: dict[str, float]
    detection: dict[str, Detection]
    flips: FlipRate
    ppo_updates: int
    env_steps_per_s_median: float | None
    task_topic: list[str]  # /dpa/task, consecutive repeats merged
    malformed: dict[str, int]
    malformed_examples: list[str]
    warnings: list[str]


@dataclass
class BlockAcrossRuns:
    index: int
    task: str  # "mixed" when the runs disagree
    metrics: dict[str, Spread]


@dataclass
class AcrossRuns:
    runs: list[str]
    blocks: list[BlockAcrossRuns]
    forgetting_per_task: dict[str, Spread]
    detection: dict[str, dict[str, Spread]]
    flips: dict[str, Spread]


@dataclass
class Analysis:
    window: int
    runs: list[RunSummary]
    across_runs: AcrossRuns | None  # only with several runs
    evaluation: list[RunEvaluation] = field(default_factory=list)  # the runs with /dpa/eval
    evaluation_across_runs: EvaluationAcrossRuns | None = None  # with several such runs
    data: list[RunData] = field(default_factory=list, repr=False)  # what was read (plots); not in JSON


# --- metrics ------------------------------------------------------------------------------


def ordered_episodes(episodes: Iterable[EpisodeSummary]) -> list[EpisodeSummary]:
    return sorted(episodes, key=lambda e: (e.env_steps, e.env))


def group_blocks(episodes: Sequence[EpisodeSummary]) -> list[list[EpisodeSummary]]:
    """Consecutive episodes (in env-step order) of the same task."""
    blocks: list[list[EpisodeSummary]] = []
    for ep in ordered_episodes(episodes):
        if blocks and blocks[-1][-1].task == ep.task:
            blocks[-1].append(ep)
        else:
            blocks.append([ep])
    return blocks


def _in_block(env_steps: int, block_index: int, start: int, end: int) -> bool:
    return (start <= env_steps if block_index == 0 else start < env_steps) and env_steps <= end


def complete_episode(episode: EpisodeSummary, longest: int) -> bool:
    """Terminated, or ran to the time limit (the run's longest episode); not cut by a switch."""
    return episode.terminated or episode.length >= longest


def summarise_blocks(
    episodes: Sequence[EpisodeSummary], stats: Sequence[UpdateStats], window: int
) -> list[Block]:
    num_envs = len({e.env for e in episodes}) or 1
    longest = max((e.length for e in episodes), default=0)
    blocks = []
    groups = group_blocks(episodes)
    for k, group in enumerate(groups):
        if k == 0:
            start = max(0, min(e.env_steps - e.length * num_envs for e in group))
        else:
            start = groups[k - 1][-1].env_steps  # the sim cut every episode at the switch
        end = group[-1].env_steps
        returns = [e.unshaped_return for e in group if complete_episode(e, longest)]
        first, last = returns[:window], returns[-window:]
        flipped = sum(e.flipped for e in group)
        rows = [r for r in stats if _in_block(r.env_steps, k, start, end)]

        def stat_mean(key: str, rows: list[UpdateStats] = rows) -> float | None:
            return mean([v for r in rows if (v := getattr(r, key)) is not None])

        blocks.append(
            Block(
                index=k,
                task=group[0].task,
                start_env_steps=start,
                end_env_steps=end,
                episodes=len(group),
                cut_episodes=len(group) - len(returns),
                return_mean=mean(returns),
                return_first_mean=mean(first),
                return_last_mean=mean(last),
                window_first=len(first),
                window_last=len(last),
                flipped_episodes=flipped,
                flipped_share=flipped / len(group),
                kl_anchor_mean=stat_mean("kl_anchor"),
                lambda_mean=stat_mean("anchor_lambda"),
            )
        )
    return blocks


def forgetting(blocks: Sequence[Block]) -> tuple[list[Forgetting], dict[str, float]]:
    """Every return to a task against the end of its previous block; the mean per task."""
    last_of_task: dict[str, Block] = {}
    returns = []
    for block in blocks:
        previous = last_of_task.get(block.task)
        if (
            previous is not None
            and previous.return_last_mean is not None
            and block.return_first_mean is not None
        ):
            returns.append(
                Forgetting(
                    block.task,
                    block.index,
                    previous.index,
                    previous.return_last_mean,
                    block.return_first_mean,
                    previous.return_last_mean - block.return_first_mean,
                )
            )
        if block.return_last_mean is not None:  # a block of cut episodes only has no "end" to compare with
            last_of_task[block.task] = block
    per_task = {}
    for task in dict.fromkeys(f.task for f in returns):
        per_task[task] = mean([f.forgetting for f in returns if f.task == task])
    return returns, per_task


def last_returns(blocks: Sequence[Block]) -> dict[str, float | None]:
    """Per task, the last-W mean of its last block: the training return it ended at."""
    return {b.task: b.return_last_mean for b in blocks}


def score_detection(method: str, event_steps: Sequence[int], switch_points: Sequence[int]) -> Detection:
    """Match a method's events to the switches: the first event after each switch, up to the next."""
    delays, alarms = match_switches(event_steps, switch_points)
    found = [d for d in delays if d is not None]
    return Detection(
        method=method,
        events=len(event_steps),
        switches=len(switch_points),
        detected=len(found),
        recall=len(found) / len(switch_points) if switch_points else None,
        delays=delays,
        median_delay=float(statistics.median(found)) if found else None,
        max_delay=max(found) if found else None,
        false_alarms=len(alarms),
        false_alarm_env_steps=alarms,
    )


def flip_rate(run: RunData, blocks: Sequence[Block]) -> FlipRate:
    episodes = len(run.episodes)
    flipped = sum(e.flipped for e in run.episodes)
    span = blocks[-1].end_env_steps - blocks[0].start_env_steps if blocks else 0
    flips = sum(f.kind == FLIP for f in run.flips)
    return FlipRate(
        episodes=episodes,
        flipped_episodes=flipped,
        flipped_share=flipped / episodes if episodes else None,
        flip_events=flips,
        recoveries=len(run.flips) - flips,
        env_steps=span,
        flips_per_million_steps=flips / span * 1e6 if span > 0 else None,
    )


def _merge_repeats(names: Sequence[str]) -> list[str]:
    return [n for i, n in enumerate(names) if i == 0 or names[i - 1] != n]


def summarise_run(run: RunData, window: int = DEFAULT_WINDOW) -> RunSummary:
    blocks = summarise_blocks(run.episodes, run.stats, window)
    switches = [b.start_env_steps for b in blocks[1:]]
    returns, per_task = forgetting(blocks)
    methods = sorted({c.method for c in run.changes})
    detection = {
        m: score_detection(m, [c.env_steps for c in run.changes if c.method == m], switches) for m in methods
    }
    task_topic = _merge_repeats(run.task_topic)
    warnings = list(run.warnings)
    if not run.episodes:
        warnings.append(
            f"{run.source}: no episode summaries on {contract.EPISODE.name}: no blocks, no returns"
        )
    elif task_topic and task_topic != [b.task for b in blocks]:
        warnings.append(
            f"{contract.TASK.name} says {task_topic}, the episodes' blocks {[b.task for b in blocks]} "
            "(the recording may have started late, or a block had no finished episode)"
        )
    rates = [r.env_steps_per_s for r in run.stats]
    return RunSummary(
        name=run.name,
        source=run.source,
        parts_read=run.parts_read,
        messages=run.messages,
        repeats_dropped=run.repeats_dropped,
        num_envs=len({e.env for e in run.episodes}),
        episodes=len(run.episodes),
        switch_points=switches,
        blocks=blocks,
        forgetting=returns,
        forgetting_per_task=per_task,
        detection=detection,
        flips=flip_rate(run, blocks),
        ppo_updates=len(run.stats),
        env_steps_per_s_median=float(statistics.median(rates)) if rates else None,
        task_topic=task_topic,
        malformed=dict(run.malformed),
        malformed_examples=list(run.malformed_examples),
        warnings=warnings,
    )


BLOCK_METRICS = (
    "episodes",
    "cut_episodes",
    "return_mean",
    "return_first_mean",
    "return_last_mean",
    "flipped_share",
    "start_env_steps",
    "end_env_steps",
)
DETECTION_METRICS = ("recall", "median_delay", "max_delay", "false_alarms")
FLIP_METRICS = ("flipped_share", "flips_per_million_steps")


def _spreads(named: Iterable[tuple[str, Iterable[float | None]]]) -> dict[str, Spread]:
    return {name: s for name, values in named if (s := spread(values)) is not None}


def across_runs(runs: Sequence[RunSummary]) -> AcrossRuns:
    blocks = []
    for k in range(max((len(r.blocks) for r in runs), default=0)):
        have = [r.blocks[k] for r in runs if k < len(r.blocks)]
        tasks = {b.task for b in have}
        blocks.append(
            BlockAcrossRuns(
                k,
                tasks.pop() if len(tasks) == 1 else "mixed",
                _spreads((m, [getattr(b, m) for b in have]) for m in BLOCK_METRICS),
            )
        )
    tasks = dict.fromkeys(t for r in runs for t in r.forgetting_per_task)
    methods = sorted({m for r in runs for m in r.detection})
    return AcrossRuns(
        runs=[r.name for r in runs],
        blocks=blocks,
        forgetting_per_task=_spreads((t, [r.forgetting_per_task.get(t) for r in runs]) for t in tasks),
        detection={
            m: _spreads(
                (k, [getattr(r.detection[m], k) for r in runs if m in r.detection]) for k in DETECTION_METRICS
            )
            for m in methods
        },
        flips=_spreads((k, [getattr(r.flips, k) for r in runs]) for k in FLIP_METRICS),
    )


def analyse(
    runs: Sequence[RunData],
    window: int = DEFAULT_WINDOW,
    references: dict[str, continual_metrics.Curve] | None = None,
) -> Analysis:
    """`references`: per task, p_i(t) of a single-task run of it (forward transfer)."""
    summaries = [summarise_run(r, window) for r in runs]
    evaluated = [
        continual_metrics.evaluate_run(
            r.name, r.evaluations, [(b.task, b.start_env_steps) for b in s.blocks], references
        )
        for r, s in zip(runs, summaries)
        if r.evaluations
    ]
    return Analysis(
        window=window,
        runs=summaries,
        across_runs=across_runs(summaries) if len(summaries) > 1 else None,
        evaluation=evaluated,
        evaluation_across_runs=continual_metrics.across_runs(evaluated) if len(evaluated) > 1 else None,
        data=list(runs),
    )
