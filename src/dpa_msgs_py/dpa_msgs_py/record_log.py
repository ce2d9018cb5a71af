"""JSON-lines logs of flat records, one JSON object a line, appended and flushed at once.

metrics.jsonl holds one UpdateStats per PPO update; eval.jsonl one EvalResult per evaluated
task and policy. A killed run keeps every line it wrote; a reader that follows the file while
it grows (`MetricsFollower`) takes only whole lines, never one still being written.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any, TypeVar

from dpa_msgs_py.records import EvalResult, UpdateStats, record_row

R = TypeVar("R")


class MetricsLog:
    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file = open(self.path, "a", encoding="utf-8")

    def write(self, record: Any) -> None:
        self._file.write(json.dumps(record_row(record)) + "\n")
        self._file.flush()

    def close(self) -> None:
        self._file.close()


class MetricsFollower:
    """The records appended to a log since the last call (the file may not exist yet)."""

    def __init__(self, path: str | Path, record: type[R] = UpdateStats) -> None:
        self.path = Path(path)
        self.record = record
        self._offset = 0

    def new_rows(self) -> list[R]:
        if not self.path.exists():
            return []
        with open(self.path, "rb") as f:
            f.seek(self._offset)
            chunk = f.read()
        complete = chunk[: chunk.rfind(b"\n") + 1]  # a line still being written waits
        self._offset += len(complete)
        names = set(self.record.__dataclass_fields__)
        rows = (json.loads(line) for line in complete.decode("utf-8").splitlines())
        return [self.record(**{k: v for k, v in row.items() if k in names}) for row in rows]


def read_metrics(path: str | Path) -> list[UpdateStats]:
    """Every whole row of a metrics.jsonl."""
    return MetricsFollower(path).new_rows()


def read_evaluations(path: str | Path) -> list[EvalResult]:
    """Every whole row of an eval.jsonl."""
    return MetricsFollower(path, EvalResult).new_rows()
