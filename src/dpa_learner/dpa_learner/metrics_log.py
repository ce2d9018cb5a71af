"""metrics.jsonl: one JSON object per PPO update, appended and flushed at once.

A killed run keeps every line it wrote; a reader that follows the file while it grows
(`MetricsFollower`) takes only whole lines, never one still being written.
"""

from __future__ import annotations

import json
from pathlib import Path

METRICS_FILE = "metrics.jsonl"


class MetricsLog:
    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._file = open(self.path, "a", encoding="utf-8")

    def write(self, row: dict) -> None:
        self._file.write(json.dumps(row) + "\n")
        self._file.flush()

    def close(self) -> None:
        self._file.close()


class MetricsFollower:
    """The rows appended to a metrics.jsonl since the last call (the file may not exist yet)."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        self._offset = 0

    def new_rows(self) -> list[dict]:
        if not self.path.exists():
            return []
        with open(self.path, "rb") as f:
            f.seek(self._offset)
            chunk = f.read()
        complete = chunk[: chunk.rfind(b"\n") + 1]  # a line still being written waits
        self._offset += len(complete)
        return [json.loads(line) for line in complete.decode("utf-8").splitlines()]
