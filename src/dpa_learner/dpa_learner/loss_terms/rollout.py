"""What the loss terms see: one update's rollout, and a minibatch of it.

Every per-sample tensor of the update (the rollout's own and those the terms prepare, such
as an anchor's actions at the rollout's states) lies side by side in one (N, C) table, so a
minibatch is one gather, and each of its fields is a contiguous copy of its columns (strided
views gave other last bits in the arithmetic that follows).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import torch

from dpa_learner.rollout_buffer import Transitions
from dpa_learner.snapshot import PolicySnapshot


class PolicyOutput(NamedTuple):
    """The policy at a minibatch, with gradients (`ActorCritic.evaluate_normalised`)."""

    log_prob: torch.Tensor  # of the minibatch's actions
    entropy: torch.Tensor
    value: torch.Tensor
    mean: torch.Tensor  # the action distribution, (B, A)
    std: torch.Tensor


@dataclass
class Minibatch:
    """Some samples of the rollout: what was stored at acting time, and the terms' columns."""

    obs: torch.Tensor  # normalised
    actions: torch.Tensor
    old_log_probs: torch.Tensor
    advantages: torch.Tensor
    returns: torch.Tensor
    old_values: torch.Tensor
    columns: dict[str, list[torch.Tensor]]  # what the terms added, by name (`Rollout.add_columns`)


class Rollout:
    """One update's input: the transitions, their observations normalised once (the
    normaliser is fixed until the update ends), and the anchors with their weight lambda."""

    def __init__(
        self,
        data: Transitions,
        normalised_obs: torch.Tensor,
        anchors: list[PolicySnapshot],
        lam: float,
        anchor_tasks: list[str] | None,
        task: str = "",
    ) -> None:
        self.data, self.normalised_obs = data, normalised_obs
        self.anchors, self.lam, self.anchor_tasks = anchors, lam, anchor_tasks
        self.task = task  # the learner's label of the task the rollout was gathered on
        own = [normalised_obs, data.actions, data.log_probs, data.advantages, data.returns, data.values]
        self._fields: dict[str, list[torch.Tensor]] = {"": own}
        self._table: tuple[torch.Tensor, dict[str, list[slice | int]]] | None = None

    def __len__(self) -> int:
        return len(self.data)

    def add_columns(self, name: str, tensors: list[torch.Tensor]) -> None:
        """Per-sample tensors (N, ...) that a term reads back per minibatch as `columns[name]`."""
        if self._table is not None:
            raise RuntimeError("columns are added while the terms prepare, before the first minibatch")
        if not name or name in self._fields:
            raise ValueError(f"column name {name!r} is empty or taken")
        self._fields[name] = tensors

    def minibatch(self, idx: torch.Tensor) -> Minibatch:
        """The samples `idx` (the table of every column is laid out at the first call)."""
        if self._table is None:
            self._table = _side_by_side(self._fields)
        table, columns = self._table
        rows = table[idx]
        fields = {name: [rows[:, c].contiguous() for c in cs] for name, cs in columns.items()}
        return Minibatch(*fields.pop(""), columns=fields)


def _side_by_side(
    fields: dict[str, list[torch.Tensor]],
) -> tuple[torch.Tensor, dict[str, list[slice | int]]]:
    """(N,) and (N, W) tensors as one (N, C) table, and where each lies in it (a slice of
    columns for a 2-D tensor, a column index for a 1-D one, so `table[:, c]` has its shape)."""
    columns: dict[str, list[slice | int]] = {}
    start = 0
    for name, tensors in fields.items():
        columns[name] = []
        for f in tensors:
            width = f.shape[1] if f.dim() == 2 else 1
            columns[name].append(slice(start, start + width) if f.dim() == 2 else start)
            start += width
    flat = [f if f.dim() == 2 else f.unsqueeze(1) for tensors in fields.values() for f in tensors]
    return torch.cat(flat, dim=1), columns
