"""Reading one recorded run back from its rosbag2 files (rosbags, no ROS graph).

One BAG is one run. It is either a recording folder of the DPA recorder (one complete bag per
split: BAG/split_0000/, BAG/split_0001/, ...) or a single rosbag2 bag folder as
`ros2 bag record` writes it (metadata.yaml + .mcap or .db3); a bare .mcap / .db3 file works
too. A split without metadata.yaml is the one a killed recorder was writing: rosbags can read
its MCAP file only if it is complete (it needs the footer index), so it is tried as a file,
and skipped with a warning when that fails. The recorder writes the last /dpa/task message
again at the start of every split with its original receive time; a message whose topic and
receive time equal one of an earlier split is such a repeat and is dropped.

Read: /dpa/episode (EpisodeSummary), /dpa/task_change (TaskChange), /dpa/flip (FlipEvent),
/dpa/learner/stats (UpdateStats), /dpa/eval (EvalResult) and /dpa/task (std_msgs/String).
Other topics are ignored.
A status (or a whole message) that does not decode is counted per topic as malformed, with
the first few reasons kept, and the reading goes on without it.
"""

from __future__ import annotations

import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rosbags.highlevel import AnyReader
from rosbags.typesys import Stores, get_typestore

from dpa_msgs_py import contract
from dpa_msgs_py.event_codec import (
    decode_events,
    episode_from_event,
    eval_result_from_event,
    flip_from_event,
    task_change_from_event,
    update_stats_from_event,
)
from dpa_msgs_py.record_log import read_evaluations
from dpa_msgs_py.records import (
    EpisodeSummary,
    EvalResult,
    FlipEvent,
    MalformedRecord,
    TaskChange,
    UpdateStats,
)

MAX_EXAMPLES = 10  # malformed reasons kept per run
READ_TOPICS = {
    t.name: t.type_name
    for t in (
        contract.EPISODE,
        contract.TASK_CHANGE,
        contract.FLIP,
        contract.LEARNER_STATS,
        contract.EVAL,
        contract.TASK,
    )
}


class NotABag(ValueError):
    """A BAG argument is neither a rosbag2 bag, a bag file nor a recording folder of splits."""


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
    stats: list[UpdateStats] = field(default_factory=list)
    evaluations: list[EvalResult] = field(default_factory=list)
    task_topic: list[str] = field(default_factory=list)  # /dpa/task messages (repeats dropped)
    malformed: dict[str, int] = field(default_factory=dict)
    malformed_examples: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)

    def count_malformed(self, topic: str, reason: str) -> None:
        self.malformed[topic] = self.malformed.get(topic, 0) + 1
        if len(self.malformed_examples) < MAX_EXAMPLES:
            self.malformed_examples.append(f"{topic}: {reason}")


def _split_number(path: Path) -> tuple[int, str]:
    digits = path.name[len(contract.SPLIT_PREFIX) :]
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
    if (path / contract.BAG_METADATA_FILE).is_file():
        return [BagPart(path)], []
    splits = sorted((p for p in path.glob(f"{contract.SPLIT_PREFIX}*") if p.is_dir()), key=_split_number)
    if not splits:
        raise NotABag(
            f"{path}: neither a rosbag2 bag (no {contract.BAG_METADATA_FILE}) nor a recording folder "
            f"(no {contract.SPLIT_PREFIX}* folders)"
        )
    parts, warnings = [], []
    for split in splits:
        if (split / contract.BAG_METADATA_FILE).is_file():
            parts.append(BagPart(split))
        elif files := sorted(split.glob("*.mcap")):
            parts.append(BagPart(files[0], unfinished_split=True))  # readable only if its footer was written
        else:
            warnings.append(
                f"{split}: no {contract.BAG_METADATA_FILE} and no .mcap file (a split the recorder was "
                "writing when it was killed; a sqlite3 one keeps nothing): skipped"
            )
    return parts, warnings


def _take_diagnostics(run: RunData, topic: str, msg: Any) -> None:
    for event in decode_events(msg):
        try:
            if topic == contract.EPISODE.name:
                run.episodes.append(episode_from_event(event))
            elif topic == contract.TASK_CHANGE.name:
                run.changes.append(task_change_from_event(event))
            elif topic == contract.FLIP.name:
                run.flips.append(flip_from_event(event))
            elif topic == contract.EVAL.name:
                run.evaluations.append(eval_result_from_event(event))
            else:
                run.stats.append(update_stats_from_event(event))
        except MalformedRecord as err:
            run.count_malformed(topic, str(err))


def _read_part(
    run: RunData, part: Path, typestore: Any, earlier: set[tuple[str, int]]
) -> set[tuple[str, int]]:
    """Read one bag (a split) into `run`; returns the (topic, receive ns) keys it held."""
    here: set[tuple[str, int]] = set()
    with AnyReader([part], default_typestore=typestore) as reader:
        wanted = []
        for conn in reader.connections:
            expected = READ_TOPICS.get(conn.topic)
            if expected is None:
                continue  # a topic the analysis does not use
            if conn.msgtype != expected:
                run.warnings.append(
                    f"{part}: {conn.topic} has type {conn.msgtype}, expected {expected}: ignored"
                )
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
                run.warnings.append(
                    f"{part.path}: reading failed after {run.messages - before} messages ({why}); "
                    "those are kept, the rest of it is skipped"
                )
            elif part.unfinished_split:
                run.warnings.append(
                    f"{part.path.parent}: no {contract.BAG_METADATA_FILE} and its MCAP file is "
                    "incomplete (the split the "
                    f"recorder was writing when it was killed): skipped ({why}); "
                    "`mcap recover` then `ros2 bag reindex` may save part of it"
                )
            else:
                run.warnings.append(f"{part.path}: could not be read ({why}): skipped")
            continue
        run.parts_read.append(str(part.path))
        if part.unfinished_split:
            run.warnings.append(
                f"{part.path.parent}: no {contract.BAG_METADATA_FILE}, but its MCAP file is complete: read"
            )
    return run


def read_reference(path: str | Path) -> list[EvalResult]:
    """The evaluations of a reference run: a run folder with eval.jsonl (`dpa train`), or a BAG."""
    path = Path(path)
    candidates = [path] if path.is_file() and path.name.endswith(".jsonl") else []
    candidates += [path / contract.EVAL_FILE, path / "learner" / contract.EVAL_FILE]
    for candidate in candidates:
        if candidate.is_file():
            try:
                return read_evaluations(candidate)
            except (ValueError, TypeError) as err:  # not JSON, or not an EvalResult's fields
                raise NotABag(f"{candidate}: not a file of evaluations ({err})") from None
    return read_run(path).evaluations
