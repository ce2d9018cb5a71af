"""lambda(t): the weight of the anchor penalty, t = env-steps since the last task switch.

* constant     lambda0
* linear       lambda0 * (1 - t / horizon), 0 from `horizon` on
* exponential  lambda0 * 0.5 ** (t / half_life)
* step         lambda0 until `horizon`, then 0
* kl_target    a budget, not a weight: lambda starts at lambda0 at each switch and after every
               update moves by dual ascent, lambda <- max(0, lambda + kl_step * (KL - kl_target)),
               so that KL(pi_anchor || pi_theta) stays near kl_target; it tightens only when the
               policy drifts further than the budget, instead of freezing it at the anchor.
"""

from __future__ import annotations

from dpa_learner.config import ANCHOR_SCHEDULES, AnchorConfig


class AnchorSchedule:
    def __init__(
        self,
        name: str,
        lam0: float,
        horizon: int = 1,
        half_life: float = 1.0,
        kl_target: float = 0.1,
        kl_step: float = 1.0,
    ) -> None:
        if name not in ANCHOR_SCHEDULES:
            raise ValueError(f"unknown anchor schedule {name!r}; known: {', '.join(ANCHOR_SCHEDULES)}")
        if lam0 < 0 or horizon < 1 or half_life <= 0 or kl_target <= 0 or kl_step <= 0:
            raise ValueError(
                "need lam0 >= 0, horizon >= 1, half_life > 0, kl_target > 0, kl_step > 0; got "
                f"{lam0}, {horizon}, {half_life}, {kl_target}, {kl_step}"
            )
        self.name, self.lam0, self.horizon, self.half_life = name, lam0, horizon, half_life
        self.kl_target, self.kl_step = kl_target, kl_step
        self.lam = lam0  # kl_target's dual variable

    @classmethod
    def from_config(cls, anchor: AnchorConfig) -> AnchorSchedule:
        return cls(
            anchor.schedule, anchor.lam, anchor.horizon, anchor.half_life, anchor.kl_target, anchor.kl_step
        )

    def __call__(self, t: int) -> float:
        if t < 0:
            raise ValueError(f"steps since the switch must be >= 0, got {t}")
        if self.name == "constant":
            return self.lam0
        if self.name == "linear":
            return self.lam0 * max(0.0, 1.0 - t / self.horizon)
        if self.name == "exponential":
            return self.lam0 * 0.5 ** (t / self.half_life)
        if self.name == "kl_target":
            return self.lam
        return self.lam0 if t < self.horizon else 0.0  # "step"

    def restart(self) -> None:
        """A task switch: a new anchor, and kl_target's lambda back at lambda0."""
        self.lam = self.lam0

    def observe(self, kl_anchor: float | None) -> None:
        """The KL to the anchor measured in an update: kl_target's dual-ascent step."""
        if self.name == "kl_target" and kl_anchor is not None:
            self.lam = max(0.0, self.lam + self.kl_step * (kl_anchor - self.kl_target))
