"""A training run's step stream on disk: what a detector reads, saved once, replayed at will.

A detector is developed on recorded streams (minutes to replay), not on new training runs
(an hour each). `StreamWriter` saves every StepBatch a detector would read, the fields it
reads (step ids, observations, final observations, actions, resets) plus the sim's true
task, in chunks of `CHUNK_BATCHES` batches (`chunk_NNNN.npz`, NumPy only: nothing in them is
executed when read); `stream.json` names the observations, actions and tasks. `read_stream`
gives the batches back as StepBatch, with the fields the detectors do not read zeroed.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from dpa_msgs_py.records import StepBatch

CHUNK_BATCHES = 1000
NAMES_FILE = "stream.json"
FIELDS = ("step_id", "env_steps", "is_reset", "task", "obs", "final_obs", "action")


class StreamError(Exception):
    """A stream folder that cannot be written or read."""


class StreamWriter:
    """Appends batches to a new stream folder; `close` writes the last, partial chunk."""

    def __init__(self, folder: Path, tasks: list[str]) -> None:
        try:
            folder.mkdir(parents=True, exist_ok=False)
        except FileExistsError:
            raise StreamError(f"{folder} exists: a stream is recorded into a new folder") from None
        self.folder, self.tasks = folder, list(tasks)
        self._rows: dict[str, list] = {f: [] for f in FIELDS}
        self._chunks = 0
        self._named = False

    def add(self, batch: StepBatch) -> None:
        if not self._named:  # the names come with the first batch
            names = {"obs_names": list(batch.obs_names), "action_names": list(batch.action_names)}
            (self.folder / NAMES_FILE).write_text(json.dumps({**names, "tasks": self.tasks}))
            self._named = True
        for field in FIELDS:  # copies: the sim reuses its buffers
            value = getattr(batch, field)
            self._rows[field].append(
                self.tasks.index(value) if field == "task" else np.array(value, copy=True)
            )
        if len(self._rows["step_id"]) == CHUNK_BATCHES:
            self._flush()

    def _flush(self) -> None:
        if self._rows["step_id"]:
            rows = {field: np.stack(values) for field, values in self._rows.items()}
            np.savez(self.folder / f"chunk_{self._chunks:04d}.npz", **rows)
            self._rows, self._chunks = {f: [] for f in FIELDS}, self._chunks + 1

    def close(self) -> None:
        self._flush()


def read_stream(folder: Path, limit: int = 0) -> Iterator[StepBatch]:
    """The stream's batches in order; with `limit`, those of its first `limit` chunks."""
    try:
        names = json.loads((folder / NAMES_FILE).read_text())
        tasks, obs_names, action_names = names["tasks"], names["obs_names"], names["action_names"]
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise StreamError(f"{folder} is not a recorded stream ({NAMES_FILE}: {err})") from err
    for path in sorted(folder.glob("chunk_*.npz"))[: limit or None]:
        try:
            with np.load(path, allow_pickle=False) as chunk:
                data = {field: chunk[field] for field in FIELDS}
        except (OSError, ValueError, KeyError) as err:
            raise StreamError(f"{path}: unreadable chunk ({err})") from err
        for i in range(len(data["step_id"])):
            yield detector_batch(
                step_id=int(data["step_id"][i]),
                obs=data["obs"][i],
                final_obs=data["final_obs"][i],
                action=data["action"][i],
                is_reset=bool(data["is_reset"][i]),
                task=tasks[int(data["task"][i])],
                env_steps=int(data["env_steps"][i]),
                obs_names=tuple(obs_names),
                action_names=tuple(action_names),
            )


def detector_batch(**fields) -> StepBatch:
    """A StepBatch of the fields a stream holds (FIELDS, the names); those it does not hold
    (rewards, ends, flips, pitch: no detector of task changes reads them) are zeros."""
    n = len(fields["obs"])
    return StepBatch(
        reward=np.zeros(n),
        reward_parts=np.zeros((n, 1)),
        terminated=np.zeros(n, bool),
        truncated=np.zeros(n, bool),
        flipped=np.zeros(n, bool),
        pitch=np.zeros(n),
        **fields,
    )
