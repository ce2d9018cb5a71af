"""JSON-lines logs of flat records, one JSON object a line, appended and flushed at once.

metrics.jsonl holds one UpdateStats per PPO update; eval.jsonl one EvalResult per evaluated
task and policy; task_changes.jsonl one TaskChange per change that a followed detector
reported; an archived cell's rechecks.jsonl one Recheck per `dpa recheck`. A killed run
keeps every line it wrote; a reader that follows the file while it grows (`MetricsFollower`)
takes only whole lines, never one still being written. A whole line that is not a record
of its kind (a corrupt or hand-edited file) is a `RecordLogError` that names the file and
the line.
"""

from __future__ import annotations

import json
import os
from pathlib import Path
from typing import Any, TypeVar

from dpa_msgs_py.records import EvalResult, Recheck, TaskChange, UpdateStats, record_row

R = TypeVar("R")


class RecordLogError(ValueError):
    """A whole line of a log that is not a record of its kind; the message names file and line."""


class MetricsLog:
    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file = open(self.path, "a", encoding="utf-8")

    def write(self, record: Any) -> None:
        self._file.write(json.dumps(record_row(record)) + "\n")
        self._file.flush()

    def close(self) -> None:
        self._file.close()


def append_record(path: str | Path, record: Any) -> None:
    """One record appended to a log without keeping it open (for rare rows: task changes)."""
    with open(path, "a", encoding="utf-8") as f:
        f.write(json.dumps(record_row(record)) + "\n")


class MetricsFollower:
    """The records appended to a log since the last call (the file may not exist yet)."""

    def __init__(self, path: str | Path, record: type[R] = UpdateStats) -> None:
        self.path = Path(path)
        self.record = record
        self._offset = 0
        self._lines = 0  # whole lines read so far: where the next one is, for an error

    def new_rows(self) -> list[R]:
        if not self.path.exists():
            return []
        with open(self.path, "rb") as f:
            f.seek(self._offset)
            chunk = f.read()
        complete = chunk[: chunk.rfind(b"\n") + 1]  # a line still being written waits
        rows = []
        for number, line in enumerate(
            complete.decode("utf-8", errors="replace").splitlines(), self._lines + 1
        ):
            try:
                rows.append(_as_record(self.record, json.loads(line)))
            except (ValueError, TypeError, AttributeError) as err:  # AttributeError: not an object
                raise RecordLogError(
                    f"{self.path} line {number} is not a record ({self.record.__name__}: {err})"
                ) from err
        self._offset += len(complete)
        self._lines += len(rows)
        return rows


def _as_record(record: type[R], row: dict) -> R:
    """A row as its record; the fields this code does not know (a newer writer's) left out."""
    return record(**{k: v for k, v in row.items() if k in record.__dataclass_fields__})


def read_metrics(path: str | Path) -> list[UpdateStats]:
    """Every whole row of a metrics.jsonl."""
    return MetricsFollower(path).new_rows()


def read_evaluations(path: str | Path) -> list[EvalResult]:
    """Every whole row of an eval.jsonl, each policy's latest scores: a policy scored again
    (by an evaluator started again, or one that a learner killed before its checkpoint made
    anew after resuming) takes the place of its earlier rows."""
    latest = {}
    for row in MetricsFollower(path, EvalResult).new_rows():
        latest[(row.eval_index, row.task, row.deterministic)] = row  # the first one's place
    return list(latest.values())


def read_task_changes(path: str | Path) -> list[TaskChange]:
    """Every whole row of a task_changes.jsonl (none when the file does not exist)."""
    return MetricsFollower(path, TaskChange).new_rows()


def read_rechecks(path: str | Path) -> list[Recheck]:
    """Every whole row of an archived cell's rechecks.jsonl (none when it was never rechecked)."""
    return MetricsFollower(path, Recheck).new_rows()


def last_rows(path: str | Path, record: type[R] = UpdateStats, max_bytes: int = 65536) -> list[R]:
    """The whole rows in a log's last `max_bytes` (a few dozen metrics rows), without reading
    the rest: a look at a long run's progress. [] when the file is missing. A line that is not
    a record (a torn write) is passed over: a look must not fail where the run went on."""
    try:
        with open(path, "rb") as f:
            size = f.seek(0, os.SEEK_END)
            f.seek(max(size - max_bytes, 0))
            chunk = f.read()
    except OSError:
        return []
    if size > max_bytes:
        chunk = chunk[chunk.find(b"\n") + 1 :]  # the first line is cut
    rows = []
    for line in chunk[: chunk.rfind(b"\n") + 1].decode("utf-8", errors="replace").splitlines():
        try:
            rows.append(_as_record(record, json.loads(line)))
        except (ValueError, TypeError, AttributeError):  # AttributeError: not an object
            continue
    return rows
