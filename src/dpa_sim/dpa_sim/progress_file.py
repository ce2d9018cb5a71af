"""The sim's progress file: where a run is (SimSession.progress), for a sim that restarts.

Written before every batch goes out, hundreds of times a second, so in place
(state_file.save_json_in_place: a rename a batch cost more than the physics of 64 envs), and
a killed sim leaves the old or the new version, never half of one; the version before is kept
beside it (sim_progress.prev.json), one batch behind, for a newest that cannot be read. No
fsync: it guards against a process that dies, not a machine that loses power.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

from dpa_runtime.state_file import Restored, StateFileError, read_json, restore, save_json_in_place
from dpa_sim.sim_session import SimOutput, SimSession

# "block" is left out by files written before the sim kept its block (SimSession finds it).
KEYS = ("env_steps", "step_id", "task", "next_switch")
OPTIONAL = ("block",)


def write_progress(path: Path, progress: dict) -> None:
    save_json_in_place(path, progress)


def _is_int(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def read_progress(path: Path) -> dict:
    """The progress in `path`; StateFileError when it is not a progress file."""
    doc = read_json(path, "a sim progress file", KEYS)
    if set(doc) - {*KEYS, *OPTIONAL}:
        raise StateFileError(path, f"is not a sim progress file: it holds {sorted(doc)}, not {list(KEYS)}")
    fits = (
        _is_int(doc["env_steps"])
        and _is_int(doc["step_id"])
        and isinstance(doc["task"], str)
        and all(doc.get(k) is None or _is_int(doc[k]) for k in ("next_switch", "block"))
    )
    if not fits:
        raise StateFileError(path, "is not a sim progress file: a value of the wrong type")
    return doc


def restore_progress(path: Path, session: SimSession) -> Restored[SimOutput] | None:
    """`session` put where the progress file left the run, or the one before it (one batch
    back) when that cannot be used, every env reset (`Restored` says which and why); None
    without either. StateFileError when neither can be used."""

    def fits(progress: dict) -> dict:
        if progress["task"] not in session.morphologies:
            raise ValueError(f"it is on task {progress['task']!r}; this sim has {session.config.tasks}")
        return progress

    restored = restore(path, read_progress, fits)
    if restored is None:
        return None
    progress = restored.value
    if restored.newest_problem is not None:
        # The newest's batch may have reached the learner, which takes a step id it has seen
        # for that latched batch: the one after it is skipped too.
        progress = {**progress, "step_id": progress["step_id"] + 1}
    return dataclasses.replace(restored, value=session.resume_progress(progress))
