"""The scoreboard's ground truth of flips: scripted ones, or found in the sim's own flags."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from dpa_msgs_py.records import StepBatch

TRUTH_MIN_STEPS = 10  # steps upside down that make a true flip


@dataclass
class TrueFlip:
    env: int
    start: int  # step id of its first step upside down
    end: int  # step id of its last
    recovered: bool  # it ended with the torso coming up (not with the episode or the stream)


class FlipTruth:
    """True flips from the sim's pitch and contact flags (see the module's definition)."""

    def __init__(self) -> None:
        self.flips: list[TrueFlip] = []
        self._start: np.ndarray | None = None  # step id the current upside-down run began (-1: none)
        self._touched: np.ndarray | None = None
        self._last = -1

    def observe(self, batch: StepBatch) -> None:
        if batch.is_reset or self._start is None:
            self._close_all(recovered=False)
            self._start = np.full(batch.num_envs, -1)
            self._touched = np.zeros(batch.num_envs, dtype=bool)
            if batch.is_reset:
                return
        step = batch.step_id
        upside_down = np.abs(batch.pitch) > math.pi / 2
        for i in np.flatnonzero(~upside_down & (self._start >= 0)):
            self._close(int(i), step - 1, recovered=True)
        began = upside_down & (self._start < 0)
        self._start[began] = step
        self._touched |= upside_down & batch.flipped
        for i in np.flatnonzero(batch.done & (self._start >= 0)):
            self._close(int(i), step, recovered=False)
        self._last = step

    def finish(self) -> list[TrueFlip]:
        self._close_all(recovered=False)
        return self.flips

    def _close_all(self, recovered: bool) -> None:
        if self._start is not None:
            for i in np.flatnonzero(self._start >= 0):
                self._close(int(i), self._last, recovered)

    def _close(self, i: int, end: int, recovered: bool) -> None:
        if end - self._start[i] + 1 >= TRUTH_MIN_STEPS and self._touched[i]:
            self.flips.append(TrueFlip(i, int(self._start[i]), int(end), recovered))
        self._start[i], self._touched[i] = -1, False
