"""lambda(t): the weight of the anchor penalty, t = env-steps since the last task switch.

* constant     lambda0
* linear       lambda0 * (1 - t / horizon), 0 from `horizon` on
* exponential  lambda0 * 0.5 ** (t / half_life)
* step         lambda0 until `horizon`, then 0
"""

from __future__ import annotations

from dpa_learner.config import ANCHOR_SCHEDULES, AnchorConfig


class AnchorSchedule:
    def __init__(self, name: str, lam0: float, horizon: int = 1, half_life: float = 1.0) -> None:
        if name not in ANCHOR_SCHEDULES:
            raise ValueError(f"unknown anchor schedule {name!r}; known: {', '.join(ANCHOR_SCHEDULES)}")
        if lam0 < 0 or horizon < 1 or half_life <= 0:
            raise ValueError(
                f"need lam0 >= 0, horizon >= 1, half_life > 0; got {lam0}, {horizon}, {half_life}"
            )
        self.name, self.lam0, self.horizon, self.half_life = name, lam0, horizon, half_life

    @classmethod
    def from_config(cls, anchor: AnchorConfig) -> AnchorSchedule:
        return cls(anchor.schedule, anchor.lam, anchor.horizon, anchor.half_life)

    def __call__(self, t: int) -> float:
        if t < 0:
            raise ValueError(f"steps since the switch must be >= 0, got {t}")
        if self.name == "constant":
            return self.lam0
        if self.name == "linear":
            return self.lam0 * max(0.0, 1.0 - t / self.horizon)
        if self.name == "exponential":
            return self.lam0 * 0.5 ** (t / self.half_life)
        return self.lam0 if t < self.horizon else 0.0  # "step"
