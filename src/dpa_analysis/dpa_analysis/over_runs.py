"""One metric over runs (seeds): its spread, its mean with a bootstrap CI, and the difference
of two settings' means with its CI and verdict. Every summary over runs is computed here.

* **spread**: mean ± sample standard deviation [min, max] (`dpa analyse`'s training-episode
  metrics, a sweep's table).
* **estimate**: the mean and a 95 % bootstrap CI (scipy.stats.bootstrap, percentile method,
  10,000 resamples, seeded: the same runs give the same interval).
* **difference**: mean(other) - mean(baseline) with the 95 % CI of Welch's t, and its
  **verdict**: "better" / "worse" where the CI excludes 0, else "no difference".
"""

from __future__ import annotations

import statistics
import warnings
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

CI_LEVEL = 0.95
CI_RESAMPLES = 10_000
CI_SEED = 0

BETTER, WORSE, NO_DIFFERENCE, TOO_FEW_SEEDS = "better", "worse", "no difference", "too few seeds"


def mean(values: Iterable[float | None]) -> float | None:
    """The mean of the values that are not None; None when there are none."""
    xs = [v for v in values if v is not None]
    return float(statistics.fmean(xs)) if xs else None


@dataclass
class Spread:
    """One metric across runs."""

    runs: int
    mean: float
    std: float | None  # sample standard deviation (ddof 1); None for one run
    min: float
    max: float


def spread(values: Iterable[float | None]) -> Spread | None:
    xs = [float(v) for v in values if v is not None]
    if not xs:
        return None
    return Spread(
        runs=len(xs),
        mean=statistics.fmean(xs),
        std=statistics.stdev(xs) if len(xs) > 1 else None,
        min=min(xs),
        max=max(xs),
    )


@dataclass
class Estimate:
    """One metric over runs: its mean and a 95 % CI (None with fewer than 2 runs)."""

    runs: int
    mean: float
    ci_low: float | None = None
    ci_high: float | None = None
    values: list[float] = field(default_factory=list)


def estimate(values: Sequence[float | None]) -> Estimate | None:
    """The mean of the values that are not None, with its percentile bootstrap CI."""
    xs = [float(v) for v in values if v is not None]
    if not xs:
        return None
    result = Estimate(len(xs), float(np.mean(xs)), values=xs)
    if len(xs) > 1:
        if len(set(xs)) == 1:
            result.ci_low = result.ci_high = xs[0]  # no spread: the bootstrap has nothing to resample
        else:
            from scipy.stats import bootstrap

            ci = bootstrap(
                (np.array(xs),),
                np.mean,
                confidence_level=CI_LEVEL,
                n_resamples=CI_RESAMPLES,
                method="percentile",
                rng=np.random.default_rng(CI_SEED),
            ).confidence_interval
            result.ci_low, result.ci_high = float(ci.low), float(ci.high)
    return result


def difference(baseline: Sequence[float], other: Sequence[float], share: bool = False) -> Estimate | None:
    """mean(other) - mean(baseline) with the 95 % CI of Welch's t (variances not assumed equal);
    of two `share`s (values in [0, 1]) the CI is cut to [-1, 1], where their difference lies.

    Not a bootstrap: with this project's 3-5 seeds a side, a percentile bootstrap interval of
    the difference excluded 0 in 13-24 % of comparisons of two normal samples of one
    distribution, Welch's in 3-6 % (`scripts/verdict_null_rate.py`): the bootstrap's verdicts
    claimed effects that are not there three to five times as often as 95 % allows."""
    from scipy.stats import ttest_ind

    a, b = np.asarray(baseline, dtype=float), np.asarray(other, dtype=float)
    if a.size == 0 or b.size == 0:
        return None
    result = Estimate(min(a.size, b.size), float(b.mean() - a.mean()))
    if a.size > 1 and b.size > 1:
        if a.var() == 0 and b.var() == 0:  # no spread on either side: the difference is exact
            result.ci_low = result.ci_high = result.mean
        else:
            with warnings.catch_warnings():  # one side's equal values (B's flip shares of 0.909):
                # scipy doubts a variance of 0, which is exact here and what Welch's t then uses
                warnings.filterwarnings("ignore", "Precision loss", RuntimeWarning)
                ci = ttest_ind(b, a, equal_var=False).confidence_interval(CI_LEVEL)
            result.ci_low, result.ci_high = float(ci.low), float(ci.high)
            if share:  # Welch's interval assumes no bounds (D's ran to +-1.3)
                result.ci_low, result.ci_high = max(result.ci_low, -1.0), min(result.ci_high, 1.0)
    return result


def verdict(diff: Estimate | None, higher_is_better: bool) -> str:
    """BETTER / WORSE when the CI of the difference excludes 0, else NO_DIFFERENCE."""
    if diff is None or diff.ci_low is None:
        return TOO_FEW_SEEDS
    if diff.ci_low <= 0 <= diff.ci_high:
        return NO_DIFFERENCE
    return BETTER if (diff.mean > 0) == higher_is_better else WORSE
