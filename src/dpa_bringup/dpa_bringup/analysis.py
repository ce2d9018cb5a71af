"""`dpa analyse BAG [BAG ...]`: what a recorded run did, read back from its rosbag2 files.

One BAG is one run. It is either a recording folder of the DPA recorder (one complete bag per
split: BAG/split_0000/, BAG/split_0001/, ...) or a single rosbag2 bag folder as
`ros2 bag record` writes it (metadata.yaml + .mcap or .db3); a bare .mcap / .db3 file works
too. A split without metadata.yaml is the one a killed recorder was writing: rosbags can read
its MCAP file only if it is complete (it needs the footer index), so it is tried as a file,
and skipped with a warning when that fails. The recorder writes the last /dpa/task message
again at the start of every split with its original receive time; a message whose topic and
receive time equal one of an earlier split is such a repeat and is dropped.

Read: /dpa/episode (EpisodeSummary), /dpa/task_change (TaskChange), /dpa/flip (FlipEvent),
/dpa/learner/stats (one "ppo_update" status per PPO update) and /dpa/task (std_msgs/String).
Other topics are ignored. A status (or a whole message) that does not decode is counted per
topic as malformed, with the first few reasons kept, and the analysis goes on without it.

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
* **Across runs** (several BAGs): per block index and per metric, the number of runs that
  have it, their mean, sample standard deviation (ddof 1, none for one run), min and max.
  A detection method is aggregated over the runs that published it.

Outputs in --out (default BAG/analysis, or ./analysis for several BAGs): returns.png,
flips.png, summary.md, summary.json. main() prints where each file is; its last line is the
path of summary.json.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import statistics
import sys
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from dpa_bringup.bag_writer import METADATA_FILE, SPLIT_PREFIX
from dpa_detector.scoring import match_switches
from dpa_msgs_py import contract
from dpa_msgs_py.event_codec import decode_events, episode_from_event, flip_from_event, task_change_from_event
from dpa_msgs_py.records import FLIP, EpisodeSummary, FlipEvent, MalformedRecord, TaskChange

DEFAULT_WINDOW = 10            # episodes at the start / end of a block that give "before" and "after"
DEFAULT_ROLLING = 20           # episodes in the plotted rolling mean
PPO_UPDATE_STATUS = "ppo_update"
MAX_EXAMPLES = 10              # malformed reasons kept per run

DIAG_TYPE, STRING_TYPE = "diagnostic_msgs/msg/DiagnosticArray", "std_msgs/msg/String"
READ_TOPICS = {
    contract.EPISODE.name: DIAG_TYPE,
    contract.TASK_CHANGE.name: DIAG_TYPE,
    contract.FLIP.name: DIAG_TYPE,
    contract.LEARNER_STATS.name: DIAG_TYPE,
    contract.TASK.name: STRING_TYPE,
}


class NotABag(ValueError):
    """A BAG argument is neither a rosbag2 bag, a bag file nor a recording folder of splits."""


# --- reading ------------------------------------------------------------------------------


@dataclass
class StatsRow:
    """One PPO update from /dpa/learner/stats: its numeric metrics (None where empty)."""

    env_steps: int
    task: str
    values: dict[str, float | None]


@dataclass
class RunData:
    """Everything read from one BAG, in recording order."""

    name: str
    source: str
    parts_read: list[str] = field(default_factory=list)
    messages: int = 0
    repeats_dropped: int = 0
    episodes: list[EpisodeSummary] = field(default_factory=list)
    changes: list[TaskChange] = field(default_factory=list)
    flips: list[FlipEvent] = field(default_factory=list)
    stats: list[StatsRow] = field(default_factory=list)
    task_topic: list[str] = field(default_factory=list)  # /dpa/task messages (repeats dropped)
    malformed: dict[str, int] = field(default_factory=dict)
    malformed_examples: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def count_malformed(self, topic: str, reason: str) -> None:
        self.malformed[topic] = self.malformed.get(topic, 0) + 1
        if len(self.malformed_examples) < MAX_EXAMPLES:
            self.malformed_examples.append(f"{topic}: {reason}")


def _split_number(path: Path) -> tuple[int, str]:
    digits = path.name[len(SPLIT_PREFIX):]
    return (int(digits), path.name) if digits.isdigit() else (sys.maxsize, path.name)


@dataclass(frozen=True)
class BagPart:
    """One thing to open: a bag folder, or an MCAP / sqlite3 file."""

    path: Path
    unfinished_split: bool = False  # a split folder without metadata.yaml: only its MCAP file


def bag_parts(path: Path) -> tuple[list[BagPart], list[str]]:
    """What to open for one BAG, in time order, and warnings about what cannot be."""
    if path.is_file():
        if path.suffix not in (".mcap", ".db3"):
            raise NotABag(f"{path}: not a .mcap or .db3 bag file")
        return [BagPart(path)], []
    if not path.is_dir():
        raise NotABag(f"{path}: no such file or folder")
    if (path / METADATA_FILE).is_file():
        return [BagPart(path)], []
    splits = sorted((p for p in path.glob(f"{SPLIT_PREFIX}*") if p.is_dir()), key=_split_number)
    if not splits:
        raise NotABag(f"{path}: neither a rosbag2 bag (no {METADATA_FILE}) nor a recording folder "
                      f"(no {SPLIT_PREFIX}* folders)")
    parts, warnings = [], []
    for split in splits:
        if (split / METADATA_FILE).is_file():
            parts.append(BagPart(split))
        elif files := sorted(split.glob("*.mcap")):
            parts.append(BagPart(files[0], unfinished_split=True))  # readable only if its footer was written
        else:
            warnings.append(f"{split}: no {METADATA_FILE} and no .mcap file (a split the recorder was "
                            "writing when it was killed; a sqlite3 one keeps nothing): skipped")
    return parts, warnings


def _parse_stats(values: dict[str, str]) -> StatsRow:
    try:
        env_steps = int(values["env_steps"])
    except (KeyError, ValueError):
        raise MalformedRecord(f"ppo_update without an integer env_steps: {values.get('env_steps')!r}") from None
    numbers: dict[str, float | None] = {}
    for key, text in values.items():
        if key in ("env_steps", "task"):
            continue
        if text == "":
            numbers[key] = None  # the learner writes None (no value yet) as ""
            continue
        try:
            numbers[key] = float(text)
        except ValueError:
            pass  # text fields (anchor ids, ...): not plotted, not summarised
    return StatsRow(env_steps, values.get("task", ""), numbers)


def _take_diagnostics(run: RunData, topic: str, msg: Any) -> None:
    for event in decode_events(msg):
        try:
            if topic == contract.EPISODE.name:
                run.episodes.append(episode_from_event(event))
            elif topic == contract.TASK_CHANGE.name:
                run.changes.append(task_change_from_event(event))
            elif topic == contract.FLIP.name:
                run.flips.append(flip_from_event(event))
            elif event.name != PPO_UPDATE_STATUS:
                raise MalformedRecord(f"status '{event.name}' is not a {PPO_UPDATE_STATUS}")
            else:
                run.stats.append(_parse_stats(event.values))
        except MalformedRecord as err:
            run.count_malformed(topic, str(err))


def _read_part(run: RunData, part: Path, typestore: Any, earlier: set[tuple[str, int]]) -> set[tuple[str, int]]:
    """Read one bag (a split) into `run`; returns the (topic, receive ns) keys it held."""
    here: set[tuple[str, int]] = set()
    with AnyReader([part], default_typestore=typestore) as reader:
        wanted = []
        for conn in reader.connections:
            expected = READ_TOPICS.get(conn.topic)
            if expected is None:
                continue  # a topic the analysis does not use
            if conn.msgtype != expected:
                run.warnings.append(f"{part}: {conn.topic} has type {conn.msgtype}, expected {expected}: ignored")
                continue
            wanted.append(conn)
        if not wanted:
            return here
        for conn, stamp, raw in reader.messages(connections=wanted):
            key = (conn.topic, stamp)
            if key in earlier:
                run.repeats_dropped += 1  # a latched message the recorder wrote again in this split
                continue
            here.add(key)
            run.messages += 1
            try:
                msg = reader.deserialize(raw, conn.msgtype)
            except Exception as err:  # a corrupt message costs itself, not the run
                run.count_malformed(conn.topic, f"message at {stamp} ns does not deserialise: {err}")
                continue
            if conn.topic == contract.TASK.name:
                run.task_topic.append(msg.data)
            else:
                _take_diagnostics(run, conn.topic, msg)
    return here


def read_run(path: str | Path, name: str | None = None) -> RunData:
    """All DPA records of one BAG (a recording folder of splits, a bag folder or a bag file)."""
    path = Path(path)
    parts, warnings = bag_parts(path)
    run = RunData(name=name or path.resolve().name, source=str(path), warnings=warnings)
    typestore = get_typestore(Stores.ROS2_JAZZY)  # for bags without type definitions; not LATEST (Kilted)
    seen: set[tuple[str, int]] = set()
    for part in parts:
        before = run.messages
        try:
            seen |= _read_part(run, part.path, typestore, seen)
        except Exception as err:  # one unreadable split costs that split, not the run
            why = f"{type(err).__name__}: {err}"
            if run.messages > before:
                run.warnings.append(f"{part.path}: reading failed after {run.messages - before} messages ({why}); "
                                    "those are kept, the rest of it is skipped")
            elif part.unfinished_split:
                run.warnings.append(
                    f"{part.path.parent}: no {METADATA_FILE} and its MCAP file is incomplete (the split the "
                    f"recorder was writing when it was killed): skipped ({why}); "
                    "`mcap recover` then `ros2 bag reindex` may save part of it")
            else:
                run.warnings.append(f"{part.path}: could not be read ({why}): skipped")
            continue
        run.parts_read.append(str(part.path))
        if part.unfinished_split:
            run.warnings.append(f"{part.path.parent}: no {METADATA_FILE}, but its MCAP file is complete: read")
    return run


# --- summary records ----------------------------------------------------------------------


@dataclass
class Block:
    """One ground-truth task block of a run."""

    index: int
    task: str
    start_env_steps: int           # the switch point into it (block 0: start of its first episode)
    end_env_steps: int             # where its last episode ended (the next switch point)
    episodes: int
    cut_episodes: int              # cut short by a switch or reset: left out of the return means
    return_mean: float | None      # complete episodes only (None: the block has none)
    return_first_mean: float | None  # first W complete episodes: just after the switch into the block
    return_last_mean: float | None   # last W complete episodes: just before the switch out of it
    window_first: int              # episodes those two means used (W, or fewer in a short block)
    window_last: int
    flipped_episodes: int
    flipped_share: float
    kl_anchor_mean: float | None   # PPO updates inside the block (None without /dpa/learner/stats)
    lambda_mean: float | None


@dataclass
class Forgetting:
    """One return to a task: what its return lost while the other task was trained."""

    task: str
    block: int
    previous_block: int
    before: float                  # last-W mean at the end of the previous block of the task
    after: float                   # first-W mean at the start of this block
    forgetting: float              # before - after


@dataclass
class Detection:
    """One detector method against the ground-truth switch points."""

    method: str
    events: int
    switches: int
    detected: int
    recall: float | None           # None when the run has no switch
    delays: list[int | None]       # per switch, env-steps (None: missed)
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
    env_steps: int                 # the span of the run's blocks
    flips_per_million_steps: float | None


@dataclass
class RunSummary:
    name: str
    source: str
    parts_read: list[str]
    messages: int
    repeats_dropped: int           # latched messages the recorder wrote again at a split's start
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
    task_topic: list[str]          # /dpa/task, consecutive repeats merged
    malformed: dict[str, int]
    malformed_examples: list[str]
    warnings: list[str]


@dataclass
class Spread:
    """One metric across runs."""

    runs: int
    mean: float
    std: float | None              # sample standard deviation (ddof 1); None for one run
    min: float
    max: float


@dataclass
class BlockAcrossRuns:
    index: int
    task: str                      # "mixed" when the runs disagree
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


# --- metrics ------------------------------------------------------------------------------


def _mean(values: Sequence[float]) -> float | None:
    return float(statistics.fmean(values)) if values else None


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


def summarise_blocks(episodes: Sequence[EpisodeSummary], stats: Sequence[StatsRow], window: int) -> list[Block]:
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

        def stat_mean(key: str) -> float | None:
            return _mean([v for r in rows if (v := r.values.get(key)) is not None])

        blocks.append(Block(
            index=k, task=group[0].task, start_env_steps=start, end_env_steps=end, episodes=len(group),
            cut_episodes=len(group) - len(returns),
            return_mean=_mean(returns), return_first_mean=_mean(first), return_last_mean=_mean(last),
            window_first=len(first), window_last=len(last),
            flipped_episodes=flipped, flipped_share=flipped / len(group),
            kl_anchor_mean=stat_mean("kl_anchor"), lambda_mean=stat_mean("lambda"),
        ))
    return blocks


def forgetting(blocks: Sequence[Block]) -> tuple[list[Forgetting], dict[str, float]]:
    """Every return to a task against the end of its previous block; the mean per task."""
    last_of_task: dict[str, Block] = {}
    returns = []
    for block in blocks:
        previous = last_of_task.get(block.task)
        if previous is not None and previous.return_last_mean is not None and block.return_first_mean is not None:
            returns.append(Forgetting(block.task, block.index, previous.index, previous.return_last_mean,
                                      block.return_first_mean, previous.return_last_mean - block.return_first_mean))
        if block.return_last_mean is not None:  # a block of cut episodes only has no "end" to compare with
            last_of_task[block.task] = block
    per_task = {}
    for task in dict.fromkeys(f.task for f in returns):
        per_task[task] = _mean([f.forgetting for f in returns if f.task == task])
    return returns, per_task


def score_detection(method: str, event_steps: Sequence[int], switch_points: Sequence[int]) -> Detection:
    """Match a method's events to the switches: the first event after each switch, up to the next."""
    delays, alarms = match_switches(event_steps, switch_points)
    found = [d for d in delays if d is not None]
    return Detection(
        method=method, events=len(event_steps), switches=len(switch_points), detected=len(found),
        recall=len(found) / len(switch_points) if switch_points else None, delays=delays,
        median_delay=float(statistics.median(found)) if found else None, max_delay=max(found) if found else None,
        false_alarms=len(alarms), false_alarm_env_steps=alarms,
    )


def flip_rate(run: RunData, blocks: Sequence[Block]) -> FlipRate:
    episodes = len(run.episodes)
    flipped = sum(e.flipped for e in run.episodes)
    span = blocks[-1].end_env_steps - blocks[0].start_env_steps if blocks else 0
    flips = sum(f.kind == FLIP for f in run.flips)
    return FlipRate(
        episodes=episodes, flipped_episodes=flipped, flipped_share=flipped / episodes if episodes else None,
        flip_events=flips, recoveries=len(run.flips) - flips, env_steps=span,
        flips_per_million_steps=flips / span * 1e6 if span > 0 else None,
    )


def _merge_repeats(names: Sequence[str]) -> list[str]:
    return [n for i, n in enumerate(names) if i == 0 or names[i - 1] != n]


def summarise_run(run: RunData, window: int = DEFAULT_WINDOW) -> RunSummary:
    blocks = summarise_blocks(run.episodes, run.stats, window)
    switches = [b.start_env_steps for b in blocks[1:]]
    returns, per_task = forgetting(blocks)
    methods = sorted({c.method for c in run.changes})
    detection = {m: score_detection(m, [c.env_steps for c in run.changes if c.method == m], switches) for m in methods}
    task_topic = _merge_repeats(run.task_topic)
    warnings = list(run.warnings)
    if not run.episodes:
        warnings.append(f"{run.source}: no episode summaries on {contract.EPISODE.name}: no blocks, no returns")
    elif task_topic and task_topic != [b.task for b in blocks]:
        warnings.append(f"{contract.TASK.name} says {task_topic}, the episodes' blocks {[b.task for b in blocks]} "
                        "(the recording may have started late, or a block had no finished episode)")
    rates = [v for r in run.stats if (v := r.values.get("env_steps_per_s")) is not None]
    return RunSummary(
        name=run.name, source=run.source, parts_read=run.parts_read, messages=run.messages,
        repeats_dropped=run.repeats_dropped,
        num_envs=len({e.env for e in run.episodes}), episodes=len(run.episodes), switch_points=switches,
        blocks=blocks, forgetting=returns, forgetting_per_task=per_task, detection=detection,
        flips=flip_rate(run, blocks), ppo_updates=len(run.stats),
        env_steps_per_s_median=float(statistics.median(rates)) if rates else None,
        task_topic=task_topic, malformed=dict(run.malformed), malformed_examples=list(run.malformed_examples),
        warnings=warnings,
    )


def spread(values: Iterable[float | None]) -> Spread | None:
    xs = [float(v) for v in values if v is not None]
    if not xs:
        return None
    return Spread(runs=len(xs), mean=statistics.fmean(xs), std=statistics.stdev(xs) if len(xs) > 1 else None,
                  min=min(xs), max=max(xs))


BLOCK_METRICS = ("episodes", "cut_episodes", "return_mean", "return_first_mean", "return_last_mean", "flipped_share",
                 "start_env_steps", "end_env_steps")
DETECTION_METRICS = ("recall", "median_delay", "max_delay", "false_alarms")
FLIP_METRICS = ("flipped_share", "flips_per_million_steps")


def _spreads(named: Iterable[tuple[str, Iterable[float | None]]]) -> dict[str, Spread]:
    return {name: s for name, values in named if (s := spread(values)) is not None}


def across_runs(runs: Sequence[RunSummary]) -> AcrossRuns:
    blocks = []
    for k in range(max((len(r.blocks) for r in runs), default=0)):
        have = [r.blocks[k] for r in runs if k < len(r.blocks)]
        tasks = {b.task for b in have}
        blocks.append(BlockAcrossRuns(k, tasks.pop() if len(tasks) == 1 else "mixed",
                                      _spreads((m, [getattr(b, m) for b in have]) for m in BLOCK_METRICS)))
    tasks = dict.fromkeys(t for r in runs for t in r.forgetting_per_task)
    methods = sorted({m for r in runs for m in r.detection})
    return AcrossRuns(
        runs=[r.name for r in runs], blocks=blocks,
        forgetting_per_task=_spreads((t, [r.forgetting_per_task.get(t) for r in runs]) for t in tasks),
        detection={m: _spreads((k, [getattr(r.detection[m], k) for r in runs if m in r.detection])
                               for k in DETECTION_METRICS) for m in methods},
        flips=_spreads((k, [getattr(r.flips, k) for r in runs]) for k in FLIP_METRICS),
    )


def analyse(runs: Sequence[RunData], window: int = DEFAULT_WINDOW) -> Analysis:
    summaries = [summarise_run(r, window) for r in runs]
    return Analysis(window=window, runs=summaries, across_runs=across_runs(summaries) if len(summaries) > 1 else None)


# --- writing ------------------------------------------------------------------------------


def _finite(value: Any) -> Any:
    """JSON has no NaN or Infinity: they become null."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list):
        return [_finite(v) for v in value]
    return value


def to_json(analysis: Analysis) -> dict:
    return _finite(dataclasses.asdict(analysis))


def _num(value: float | int | None, digits: int = 1) -> str:
    if value is None:
        return "-"
    if isinstance(value, int):
        return str(value)
    return f"{value:.{digits}f}"


def _pct(share: float | None) -> str:
    return "-" if share is None else f"{share:.1%}"


def _spread_text(s: Spread | None, digits: int = 1) -> str:
    if s is None:
        return "-"
    std = "" if s.std is None else f" ± {s.std:.{digits}f}"
    return f"{s.mean:.{digits}f}{std} [{s.min:.{digits}f}, {s.max:.{digits}f}] (n={s.runs})"


DEFINITIONS_MD = """\
## Definitions

* **Blocks**: episodes in order of the env-step at which they ended, split where their task
  changes (the sim cuts every episode at a switch). A block starts at the switch point (block 0:
  at its first episode's start) and ends at its last episode.
* **Return**: the unshaped episode return (run + ctrl). *first W* / *last W*: mean over the
  first / last W episodes of the block, just after / just before a switch. Episodes cut short
  by a switch (not terminated, shorter than the run's longest) are left out of all return
  means: *(cut)* counts them.
* **Forgetting**: for every block returning to task i, (last-W mean of the previous block of
  task i) - (first-W mean of this block); averaged per task. Continual World's
  F_i = p_i(end of task i) - p_i(end of training), measured when training returns to task i.
  Positive: forgotten; negative: backward transfer.
* **Detection** per method: switch k at s_k is detected by the method's first event e with
  s_k < e <= s_(k+1) (the last window is open-ended); delay = e - s_k env-steps. Other events
  are false alarms. Recall = detected / switches.
* **Flips**: flipped episodes / episodes; flip events (not recoveries) per 1M env-steps.
* **Across runs**: mean ± sample std [min, max] (n = runs that have the value).
"""


def to_markdown(analysis: Analysis) -> str:
    w = analysis.window
    out = [f"# DPA run analysis ({len(analysis.runs)} run{'s' if len(analysis.runs) != 1 else ''}, W = {w})", ""]
    for run in analysis.runs:
        out += [f"## Run {run.name}", "",
                f"{run.source}: {len(run.parts_read)} bag(s) read, {run.messages} messages, {run.episodes} episodes "
                f"from {run.num_envs} envs, {run.ppo_updates} PPO updates"
                + (f", median {run.env_steps_per_s_median:.0f} env-steps/s" if run.env_steps_per_s_median else ""), ""]
        out += ["| block | task | start | end | episodes (cut) | mean return | first W (after switch) "
                "| last W (before switch) | flipped | KL anchor | lambda |",
                "|---|---|---|---|---|---|---|---|---|---|---|"]
        for b in run.blocks:
            out.append(f"| {b.index} | {b.task} | {b.start_env_steps} | {b.end_env_steps} "
                       f"| {b.episodes} ({b.cut_episodes}) | {_num(b.return_mean)} | {_num(b.return_first_mean)} "
                       f"| {_num(b.return_last_mean)} "
                       f"| {_pct(b.flipped_share)} | {_num(b.kl_anchor_mean, 4)} | {_num(b.lambda_mean, 3)} |")
        out.append("")
        if run.forgetting:
            out += ["| task | block | previous block | before | after | forgetting |", "|---|---|---|---|---|---|"]
            out += [f"| {f.task} | {f.block} | {f.previous_block} | {_num(f.before)} | {_num(f.after)} "
                    f"| {_num(f.forgetting)} |" for f in run.forgetting]
            out += ["", "Forgetting per task: "
                    + ", ".join(f"{t} {_num(v)}" for t, v in run.forgetting_per_task.items()), ""]
        else:
            out += ["No return to an earlier task: no forgetting to measure.", ""]
        if run.detection:
            out += ["| method | events | detected | recall | median delay | max delay | false alarms |",
                    "|---|---|---|---|---|---|---|"]
            out += [f"| {d.method} | {d.events} | {d.detected}/{d.switches} | {_num(d.recall, 2)} "
                    f"| {_num(d.median_delay, 0)} | {_num(d.max_delay)} | {d.false_alarms} |"
                    for d in run.detection.values()]
        else:
            out.append(f"No events on {contract.TASK_CHANGE.name}.")
        fr = run.flips
        out += ["", f"Flips: {fr.flipped_episodes}/{fr.episodes} episodes flipped "
                f"({_pct(fr.flipped_share)}), {fr.flip_events} flip events "
                f"({_num(fr.flips_per_million_steps)} per 1M env-steps), {fr.recoveries} recoveries.", ""]
        if run.malformed:
            out += [f"Malformed (skipped): {run.malformed}", ""] + [f"* {e}" for e in run.malformed_examples] + [""]
        if run.warnings:
            out += ["Warnings:", ""] + [f"* {m}" for m in run.warnings] + [""]
    ar = analysis.across_runs
    if ar is not None:
        out += [f"## Across runs ({', '.join(ar.runs)})", "",
                "| block | task | first W (after switch) | last W (before switch) | mean return | flipped |",
                "|---|---|---|---|---|---|"]
        for b in ar.blocks:
            m = b.metrics
            out.append(f"| {b.index} | {b.task} | {_spread_text(m.get('return_first_mean'))} "
                       f"| {_spread_text(m.get('return_last_mean'))} | {_spread_text(m.get('return_mean'))} "
                       f"| {_spread_text(m.get('flipped_share'), 3)} |")
        out.append("")
        for task, s in ar.forgetting_per_task.items():
            out.append(f"* forgetting {task}: {_spread_text(s)}")
        for method, metrics in ar.detection.items():
            out.append(f"* {method}: " + "; ".join(f"{k} {_spread_text(s, 2)}" for k, s in metrics.items()))
        for key, s in ar.flips.items():
            out.append(f"* {key}: {_spread_text(s, 3)}")
        out.append("")
    return "\n".join(out) + "\n" + DEFINITIONS_MD


def _run_names(paths: Sequence[Path]) -> list[str]:
    names = [p.resolve().name for p in paths]
    return [f"{n}#{i + 1}" if names.count(n) > 1 else n for i, n in enumerate(names)]


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dpa analyse", description=(
        "Plots and tables from recorded DPA runs: returns.png, flips.png, summary.md, summary.json. "
        "Each BAG is one run: a recording folder of splits, a rosbag2 bag folder or a bag file."))
    parser.add_argument("bags", nargs="+", metavar="BAG")
    parser.add_argument("--out", default=None,
                        help="output folder (default: BAG/analysis, or ./analysis for several BAGs)")
    parser.add_argument("--window", type=int, default=DEFAULT_WINDOW,
                        help="episodes at the start / end of a block that give its return after / before a switch")
    parser.add_argument("--rolling", type=int, default=DEFAULT_ROLLING, help="episodes in the plotted rolling mean")
    return parser


def main(argv: list[str] | None = None) -> int:
    """0: written; 1: written, but no run had an episode; 2: a BAG could not be opened (nothing written)."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    if args.window < 1 or args.rolling < 1:
        print("dpa analyse: --window and --rolling must be >= 1", file=sys.stderr)
        return 2
    paths = [Path(b) for b in args.bags]
    out = Path(args.out) if args.out else (paths[0] / "analysis" if len(paths) == 1 else Path("analysis"))
    runs = []
    for path, name in zip(paths, _run_names(paths)):
        try:
            run = read_run(path, name)
        except NotABag as err:
            print(f"dpa analyse: {err}", file=sys.stderr)
            return 2
        for warning in run.warnings:
            print(f"dpa analyse: warning: {warning}", file=sys.stderr)
        bad = sum(run.malformed.values())
        print(f"read {run.name}: {len(run.parts_read)} bag(s), {run.messages} messages, {len(run.episodes)} episodes, "
              f"{len(run.changes)} task-change and {len(run.flips)} flip events, {len(run.stats)} PPO updates"
              + (f", {bad} malformed statuses skipped" if bad else ""))
        runs.append(run)

    analysis = analyse(runs, args.window)
    from dpa_bringup.analysis_plots import plot_flips, plot_returns  # matplotlib only when writing

    out.mkdir(parents=True, exist_ok=True)
    plot_returns(runs, analysis.runs, out / "returns.png", rolling=args.rolling)
    plot_flips(runs, analysis.runs, out / "flips.png")
    (out / "summary.md").write_text(to_markdown(analysis), encoding="utf-8")
    json_path = out / "summary.json"
    json_path.write_text(json.dumps(to_json(analysis), indent=2) + "\n", encoding="utf-8")
    for label, name in (("returns plot", "returns.png"), ("flips plot", "flips.png"), ("summary", "summary.md")):
        print(f"{label}: {out / name}")
    print(json_path)  # the last line: where the machine-readable summary is
    return 0 if any(r.episodes for r in runs) else 1


if __name__ == "__main__":
    sys.exit(main())
