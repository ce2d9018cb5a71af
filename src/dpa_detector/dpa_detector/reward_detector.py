"""The seed paper's first task-change detector: a sustained decline of episode returns.

The detector adds up each env's rewards itself and judges every episode as it ends
(done = terminated | truncated). It is never told why an episode ended, so one rule keeps
cut episodes out: a *truncated* episode shorter than `min_episode_steps` (a reset, a task
switch, anything that stopped it early) says nothing about how well the policy runs and is
not judged; an episode that *terminated* (the optional end on a flip) always is, since a
short one is a real failure.

Each judged return x is compared with the recent returns' own level and spread: the mean m
and standard deviation s of the last `reference_episodes` judged returns. Its decline score
z = (m - x) / s goes to a one-sided CUSUM (`sequential_test.Cusum`), which fires when the
returns have stayed below their recent level for long enough: while a learning policy
improves, z is mostly negative and, less the slack k, adds no evidence. A return enters the
reference only while the CUSUM holds no evidence (statistic 0), so a slow decline cannot
become its own reference. After firing, the detector labels a new task (returns cannot tell
which known task came back), forgets the reference and re-learns it from the next returns.

The defaults were picked by a sweep on tuning streams (seed 100; the scoreboard uses 0) of
`dpa detect-eval`'s random-action and anchor-policy streams, over k {0.25, 0.5, 1},
h {4 .. 32}, reference {16, 32, 64, 128}, min reference {16, 32} and spread floor
{0, 1, 5%}: the fewest false alarms (none), then the highest recall, then the shortest
median delay. Returns are in lockstep here (16 envs end their episodes together), so one
round of episodes is 16 samples of evidence: h = 24 needs a drop of ~2.5 sds held by one
round, or a smaller one held longer.
"""

from __future__ import annotations

from collections import deque

import numpy as np

from dpa_detector.change_detector import ChangeDetector
from dpa_detector.config import RewardDetectorConfig
from dpa_detector.sequential_test import Cusum
from dpa_msgs_py.records import StepBatch, TaskChange


class RewardDeclineDetector(ChangeDetector):
    method = "reward"

    def __init__(self, config: RewardDetectorConfig | None = None) -> None:
        super().__init__()
        self.config = config or RewardDetectorConfig()
        self.config.validate()
        self.cusum = Cusum(self.config.cusum_k, self.config.cusum_h)
        self.reference: deque[float] = deque(maxlen=self.config.reference_episodes)
        self._returns: np.ndarray | None = None  # running return of each env's episode
        self._lengths: np.ndarray | None = None
        self._partial: np.ndarray | None = None  # episode began before what we saw: return unknown
        self._last_step_id: int | None = None

    def observe(self, batch: StepBatch) -> list[TaskChange]:
        follows = self._last_step_id is not None and batch.step_id == self._last_step_id + 1
        self._last_step_id = batch.step_id
        if batch.is_reset or not follows or self._returns is None or len(self._returns) != batch.num_envs:
            # A reset starts every episode afresh; after a gap (a lost batch, a late start)
            # the running episodes' returns are unknown until they end.
            self._returns = np.zeros(batch.num_envs)
            self._lengths = np.zeros(batch.num_envs, dtype=np.int64)
            self._partial = np.full(batch.num_envs, not batch.is_reset)
            if batch.is_reset:
                return []
        self._returns += batch.reward
        self._lengths += 1
        changes = []
        for i in np.flatnonzero(batch.done):
            whole = batch.terminated[i] or self._lengths[i] >= self.config.min_episode_steps
            if whole and not self._partial[i]:
                change = self._judge(float(self._returns[i]), batch)
                if change is not None:
                    changes.append(change)
            self._returns[i], self._lengths[i], self._partial[i] = 0.0, 0, False
        return changes

    def _judge(self, episode_return: float, batch: StepBatch) -> TaskChange | None:
        """Test one finished episode's return; a TaskChange when it completes a decline."""
        cfg = self.config
        if len(self.reference) < cfg.min_reference:
            self.reference.append(episode_return)
            return None
        ref = np.asarray(self.reference)
        mean = float(ref.mean())
        spread = max(float(ref.std(ddof=1)), cfg.min_relative_spread * abs(mean), 1e-6)
        z = (mean - episode_return) / spread
        score = (
            self.cusum.statistic + z - cfg.cusum_k
        )  # the statistic after this value (the test restarts on firing)
        if self.cusum.update([z]) is not None:
            self.reference.clear()
            return self._change(batch, score=score, threshold=cfg.cusum_h)
        if self.cusum.statistic == 0.0:
            self.reference.append(episode_return)
        return None

    @property
    def statistic(self) -> float:
        return self.cusum.statistic
