"""Anchors on disk: policy snapshots that survive a restart of the learner.

The store is a folder:

    index.json        {"version": 1, "next_number": 7, "pinned": "vanilla-00003",
                       "anchors": [{"id", "task", "env_steps", "score", "time", "file"}, ...]}
    vanilla-00003.pt  one snapshot: torch.save of a dict of plain tensors

Every file is written atomically (a temporary file in the same folder, fsync, os.replace),
so a crash leaves either the old or the new version, never half a file; the index before the
last change is kept as index.prev.json. Files are read through `dpa_runtime.state_file`:
weight files as tensors only (`weights_only=True`), so a weight file cannot run code.

A weight file that is missing or unusable raises `AnchorStoreError` naming it, and the other
anchors are still served. An unusable index falls back to index.prev.json (said in one logged
line; the unusable one kept as index.json.unreadable); when that cannot be used either,
opening the store raises AnchorStoreError, and nothing in the folder is touched.
"""

from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import asdict, dataclass, fields
from pathlib import Path

import torch

from dpa_learner.snapshot import PolicySnapshot
from dpa_msgs_py.contract import check_task_name
from dpa_runtime.atomic_file import write_atomic
from dpa_runtime.state_file import StateFileError, read_json, read_torch, restore, save_json

log = logging.getLogger(__name__)

INDEX_FILE = "index.json"
INDEX_VERSION = 1


class AnchorStoreError(StateFileError):
    """A file of the anchor store cannot be used; `file` says which and `reason` why."""

    def __init__(self, file: str | Path, reason: str) -> None:
        super().__init__(file, reason)
        self.file = str(file)


@dataclass(frozen=True)
class AnchorEntry:
    id: str
    task: str
    env_steps: int  # learner env-steps when the snapshot was taken
    score: float  # what the anchor was judged by (e.g. mean return); higher is better
    time: float  # Unix time it was added
    file: str  # weight file name inside the store's folder


class AnchorStore:
    def __init__(self, folder: str | Path, max_per_task: int = 5) -> None:
        if max_per_task < 1:
            raise ValueError(f"max_per_task must be >= 1, got {max_per_task}")
        self.folder = Path(folder)
        self.folder.mkdir(parents=True, exist_ok=True)
        self.max_per_task = max_per_task
        self._entries: dict[str, AnchorEntry] = {}  # in the order they were added
        self._pinned: str | None = None
        self._next_number = 0
        self._open_index()

    # --- what is stored -------------------------------------------------------------------

    def list(self, task: str | None = None) -> list[AnchorEntry]:
        """Every anchor (or those of `task`), oldest first."""
        return [e for e in self._entries.values() if task is None or e.task == task]

    def best(self, task: str) -> AnchorEntry | None:
        """The highest-scoring anchor of `task`, or None when it has none."""
        return max(self.list(task), key=lambda e: e.score, default=None)

    @property
    def pinned(self) -> AnchorEntry | None:
        """The anchor a user chose to use whatever the scores say (None: no pin)."""
        return None if self._pinned is None else self._entries[self._pinned]

    def get(self, anchor_id: str) -> PolicySnapshot:
        """Load one anchor; AnchorStoreError if its weight file is missing or unusable."""
        return _read_weights(self.folder / self._entry(anchor_id).file)

    def check(self) -> None:
        """AnchorStoreError for the first anchor whose weight file cannot be used (a resume
        finds a damaged anchor now, not at the task switch that would choose it)."""
        for entry in self.list():
            self.get(entry.id)

    def snapshots(self, task: str | None = None) -> dict[str, PolicySnapshot]:
        """Every anchor that loads (or those of `task`); each one that does not is logged and skipped."""
        loaded = {}
        for entry in self.list(task):
            try:
                loaded[entry.id] = self.get(entry.id)
            except AnchorStoreError as err:
                log.error("skipping anchor %s: %s", entry.id, err)
        return loaded

    # --- changing what is stored ----------------------------------------------------------

    def add(self, snapshot: PolicySnapshot, task: str, env_steps: int, score: float) -> AnchorEntry | None:
        """Store a snapshot; None when `task` is full and it scores no better than the worst kept.

        At most `max_per_task` anchors are kept per task: the worst-scoring one is dropped,
        never the pinned one.
        """
        check_task_name(task)  # task names become file names
        if not math.isfinite(score):
            raise ValueError(f"score must be finite, got {score}")
        kept = self.list(task)
        if len(kept) >= self.max_per_task:
            worst = self._worst_droppable(task)
            if worst is None or score <= worst.score:
                return None
        anchor_id = self._new_id(task)
        entry = AnchorEntry(anchor_id, task, int(env_steps), float(score), time.time(), f"{anchor_id}.pt")
        state = snapshot.state_dict()
        write_atomic(self.folder / entry.file, lambda f: torch.save(state, f))
        self._entries[anchor_id] = entry

        dropped = []
        while len(self.list(task)) > self.max_per_task:
            worst = self._worst_droppable(task)
            dropped.append(self._entries.pop(worst.id))
        self._write_index()
        # Weight files go only once the index no longer names them: a crash in between
        # leaves a stray file, never an entry without its file.
        for entry_gone in dropped:
            (self.folder / entry_gone.file).unlink(missing_ok=True)
        return entry

    def pin(self, anchor_id: str) -> None:
        self._pinned = self._entry(anchor_id).id
        self._write_index()

    def unpin(self) -> None:
        self._pinned = None
        self._write_index()

    # --- a run's checkpoint ---------------------------------------------------------------

    def export(self) -> dict:
        """The whole store as plain data and tensors: its index and every weight file that loads."""
        weights = {}
        for entry in self.list():
            try:
                weights[entry.id] = self.get(entry.id).state_dict()
            except AnchorStoreError as err:
                log.error("anchor %s is left out of the export: %s", entry.id, err)
        return {"index": json.dumps(self._index_doc()), "weights": weights}

    def restore(self, exported: dict) -> None:
        """Make the folder hold exactly an `export()`: its anchors are written back (a damaged
        weight file is said and replaced by the export's copy), the ones added since are
        removed. ValueError (nothing changed) on an export that is not one."""
        entries, pinned, next_number = _parse_index(exported["index"].encode("utf-8"))
        weights = exported["weights"]
        for entry in entries.values():
            if entry.id in weights:
                state = PolicySnapshot.from_state_dict(weights[entry.id]).state_dict()
                path = self.folder / entry.file
                if path.exists():
                    try:
                        _read_weights(path)
                    except AnchorStoreError as err:
                        log.warning("%s; written again from the run checkpoint's copy", err)
                write_atomic(path, lambda f, state=state: torch.save(state, f))
        gone = [e for e in self._entries.values() if e.id not in entries]
        self._entries, self._pinned, self._next_number = entries, pinned, next_number
        self._write_index()
        for entry in gone:
            (self.folder / entry.file).unlink(missing_ok=True)

    # --- helpers --------------------------------------------------------------------------

    def _entry(self, anchor_id: str) -> AnchorEntry:
        if anchor_id not in self._entries:
            raise KeyError(f"no anchor {anchor_id!r} in {self.folder}; known: {sorted(self._entries)}")
        return self._entries[anchor_id]

    def _worst_droppable(self, task: str) -> AnchorEntry | None:
        droppable = [e for e in self.list(task) if e.id != self._pinned]
        return min(droppable, key=lambda e: e.score, default=None)

    def _new_id(self, task: str) -> str:
        # Skip numbers whose file exists (left over from an index that was set aside).
        while True:
            anchor_id = f"{task}-{self._next_number:05d}"
            self._next_number += 1
            if not (self.folder / f"{anchor_id}.pt").exists():
                return anchor_id

    def _open_index(self) -> None:
        """The index, or the one before it when it cannot be used (said in one line); an
        anchor whose weight file went with the last change is left out of the one before."""
        try:
            restored = restore(self.folder / INDEX_FILE, _read_index, lambda parsed: parsed)
        except StateFileError as err:
            raise AnchorStoreError(err.path, err.reason) from None
        if restored is None:
            return
        self._entries, self._pinned, self._next_number = restored.value
        if restored.newest_problem is None:
            return
        gone = [e.id for e in self._entries.values() if not (self.folder / e.file).is_file()]
        for anchor_id in gone:
            del self._entries[anchor_id]
        if self._pinned in gone:
            self._pinned = None
        left_out = f"; left out {gone}, whose weight files are gone" if gone else ""
        log.warning(restored.fallback_line(f"anchors {list(self._entries)}{left_out}"))
        self._write_index()  # whole again: the next open reads it as usual

    def _index_doc(self) -> dict:
        return {
            "version": INDEX_VERSION,
            "next_number": self._next_number,
            "pinned": self._pinned,
            "anchors": [asdict(e) for e in self._entries.values()],
        }

    def _write_index(self) -> None:
        save_json(self.folder / INDEX_FILE, self._index_doc())  # the one before: index.prev.json


def _read_weights(path: Path) -> PolicySnapshot:
    try:
        state = read_torch(path, "an anchor weight file")
    except StateFileError as err:
        raise AnchorStoreError(path, err.reason) from None
    if not all(isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in state.items()):
        raise AnchorStoreError(path, "is not an anchor weight file: it holds more than named tensors")
    if not all(torch.isfinite(v).all() for v in state.values() if v.is_floating_point()):
        raise AnchorStoreError(path, "holds weights that are NaN or Inf")
    try:
        return PolicySnapshot.from_state_dict(state)
    except (ValueError, RuntimeError, KeyError, IndexError):
        raise AnchorStoreError(path, "holds tensors that do not make a policy (another file's?)") from None


def _read_index(path: Path) -> tuple[dict[str, AnchorEntry], str | None, int]:
    doc = read_json(path, "an anchor index", ("version", "anchors", "next_number"))
    try:
        return _parse_doc(doc)
    except ValueError as err:
        raise StateFileError(path, f"is not an anchor index ({err})") from None


def _parse_index(raw: bytes) -> tuple[dict[str, AnchorEntry], str | None, int]:
    """The index's entries, pinned id and next number; ValueError on anything unexpected."""
    return _parse_doc(json.loads(raw.decode("utf-8")))  # both errors are ValueErrors


def _parse_doc(doc: object) -> tuple[dict[str, AnchorEntry], str | None, int]:
    if not isinstance(doc, dict) or doc.get("version") != INDEX_VERSION:
        raise ValueError(f"not a version {INDEX_VERSION} anchor index")
    anchors, pinned, next_number = doc.get("anchors"), doc.get("pinned"), doc.get("next_number")
    if not isinstance(anchors, list) or not _is_int(next_number) or next_number < 0:
        raise ValueError("'anchors' must be a list and 'next_number' an integer >= 0")
    entries = {}
    for raw_entry in anchors:
        entry = _parse_entry(raw_entry)
        if entry.id in entries:
            raise ValueError(f"anchor id {entry.id!r} appears twice")
        entries[entry.id] = entry
    if pinned is not None and pinned not in entries:
        raise ValueError(f"pinned anchor {pinned!r} is not in the index")
    return entries, pinned, next_number


def _parse_entry(raw: object) -> AnchorEntry:
    names = {f.name for f in fields(AnchorEntry)}
    if not isinstance(raw, dict) or set(raw) != names:
        raise ValueError(f"an anchor entry must have exactly the keys {sorted(names)}, got {raw!r}")
    ok = (
        all(isinstance(raw[k], str) for k in ("id", "task", "file"))
        and _is_int(raw["env_steps"])
        and all(_is_int(raw[k]) or isinstance(raw[k], float) for k in ("score", "time"))
    )
    if not ok:
        raise ValueError(f"anchor entry has a value of the wrong type: {raw!r}")
    # The file must be a plain name inside the folder: an index cannot point elsewhere.
    if Path(raw["file"]).name != raw["file"] or raw["file"].startswith("."):
        raise ValueError(f"anchor file {raw['file']!r} is not a plain file name")
    return AnchorEntry(
        raw["id"], raw["task"], raw["env_steps"], float(raw["score"]), float(raw["time"]), raw["file"]
    )


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)
