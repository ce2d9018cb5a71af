"""The checkpoint of an in-process run (`dpa train`): the sim, the learner, the anchor store and
the task labeller (the detector a run follows) together, taken right after an update.

In-process nothing else is in flight at that point (the evaluator has scored every policy
the learner published before the next batch), so `dpa train --resume` goes on from it with
the very numbers of a run that never stopped. The file is one `torch.save` of tensors and
plain data, written atomically with the one before kept beside it (run_checkpoint.prev.pt),
and read back as tensors and plain data only (`dpa_runtime.state_file`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from dpa_learner.continual_learner import ContinualLearner
from dpa_runtime.state_file import StateFileError, read_torch, save_torch
from dpa_sim.sim_session import SimSession

if TYPE_CHECKING:
    from dpa_bringup.task_labeller import TaskLabeller

VERSION = 1
KEYS = ("version", "sim", "learner", "anchors")


def _to_torch(value: Any) -> Any:
    """NumPy arrays (and scalars) as tensors (and numbers), through dicts, lists and tuples."""
    if isinstance(value, np.ndarray):
        return torch.from_numpy(value.copy())
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {k: _to_torch(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(_to_torch(v) for v in value)
    return value


def _to_numpy(value: Any) -> Any:
    if isinstance(value, torch.Tensor):
        return value.numpy()
    if isinstance(value, dict):
        return {k: _to_numpy(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return type(value)(_to_numpy(v) for v in value)
    return value


def save_run_checkpoint(
    path: Path, session: SimSession, learner: ContinualLearner, labeller: TaskLabeller
) -> None:
    state = {
        "version": VERSION,
        "sim": _to_torch(session.state_dict()),
        "learner": learner.state_dict(),
        "anchors": learner.store.export(),
        "labeller": labeller.state_dict(),  # (tensors and plain data already)
    }
    save_torch(path, state)  # the one before kept as run_checkpoint.prev.pt


def read_run_checkpoint(path: Path) -> dict:
    """A run checkpoint's contents; StateFileError when the file is not one (of this version)."""
    state = read_torch(path, "a run checkpoint", KEYS)
    if state["version"] != VERSION:
        raise StateFileError(path, f"is a run checkpoint of version {state['version']}, not {VERSION}")
    return state


def load_run_checkpoint(
    state: dict, session: SimSession, learner: ContinualLearner, labeller: TaskLabeller
) -> None:
    """Put a freshly built session, learner (and its anchor store) and labeller where the
    checkpoint's `state` left them; one of `state_file.MISFIT_ERRORS` for another run's."""
    session.load_state_dict(_to_numpy(state["sim"]))
    learner.store.restore(state["anchors"])  # first: the learner loads its anchors from it
    learner.load_state_dict(state["learner"])
    labeller.load_state_dict(state.get("labeller", {}))  # (none in an oracle run's older checkpoints)
