"""When is the current policy good enough on a task to be kept as an anchor?

E[R] on task i is estimated as the mean of the last K finished episode returns on that
task; the policy is good when that mean reaches the task's threshold tau_i (`default` for
a task without one of its own, such as a detector's label). Until K episodes have been
seen on a task it is not good.
"""

from __future__ import annotations

from collections import deque

from dpa_learner.config import AnchorConfig


class IsGoodPolicy:
    def __init__(self, thresholds: dict[str, float], window: int, default: float = float("inf")) -> None:
        if window < 1:
            raise ValueError(f"window must be >= 1, got {window}")
        self.thresholds = dict(thresholds)
        self.default = default
        self.window = window
        self._returns: dict[str, deque[float]] = {}

    @classmethod
    def from_config(cls, anchor: AnchorConfig) -> IsGoodPolicy:
        return cls(anchor.thresholds(), anchor.good_window, anchor.default_tau)

    def update(self, task: str, episode_return: float) -> None:
        self._returns.setdefault(task, deque(maxlen=self.window)).append(float(episode_return))

    def mean_return(self, task: str) -> float | None:
        """Mean of the last K returns on `task`, or None before K episodes."""
        returns = self._returns.get(task, ())
        return sum(returns) / len(returns) if len(returns) == self.window else None

    def threshold(self, task: str) -> float:
        return self.thresholds.get(task, self.default)

    def is_good(self, task: str) -> bool:
        mean = self.mean_return(task)
        return mean is not None and mean >= self.threshold(task)
