"""How often the report's intervals mislead with this project's few seeds (not run by CI).

    python scripts/verdict_null_rate.py [--trials 2000]

Two questions, answered by simulation with normal samples (seeded):

* a difference from the baseline: how often does its 95 % interval exclude 0 when both
  settings' seeds come from one distribution (a false "better" or "worse")? For the
  percentile bootstrap of the difference of means (each side resampled on its own, as the
  report did before) and for Welch's t (`dpa_analysis.over_runs.difference`, what it does now);
  a 95 % interval should do so in 5 % of the cases;
* a table's interval (`dpa_analysis.over_runs.estimate`, percentile bootstrap of the
  mean): how often does it hold the true mean? It should in 95 %.
"""

from __future__ import annotations

import argparse

import numpy as np

from dpa_analysis.over_runs import CI_LEVEL, CI_RESAMPLES, difference, estimate

SEEDS = ((5, 5), (5, 3), (3, 3), (5, 2))  # (baseline, other): the seed counts the report compares


def bootstrap_excludes_zero(a: np.ndarray, b: np.ndarray, rng: np.random.Generator) -> bool:
    draws = rng.choice(b, (CI_RESAMPLES, b.size)).mean(1) - rng.choice(a, (CI_RESAMPLES, a.size)).mean(1)
    tail = (1 - CI_LEVEL) / 2 * 100
    low, high = np.percentile(draws, [tail, 100 - tail])
    return not low <= 0 <= high


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--trials", type=int, default=2000, help="simulated comparisons per row")
    trials = parser.parse_args().trials
    rng = np.random.default_rng(0)
    print("| seeds (other against baseline) | bootstrap: false effects | Welch's t: false effects |")
    print("|---|---|---|")
    for n_base, n_other in SEEDS:
        boot = welch = 0
        for _ in range(trials):
            a, b = rng.normal(size=n_base), rng.normal(size=n_other)
            boot += bootstrap_excludes_zero(a, b, rng)
            d = difference(a, b)
            welch += not d.ci_low <= 0 <= d.ci_high
        print(f"| {n_other} against {n_base} | {boot / trials:.3f} | {welch / trials:.3f} |")
    print()
    print("| seeds | the table's bootstrap interval held the true mean |")
    print("|---|---|")
    for n in (3, 5):
        held = 0
        for _ in range(trials // 2):  # scipy's bootstrap is the slow part
            e = estimate(list(rng.normal(size=n)))
            held += e.ci_low <= 0 <= e.ci_high
        print(f"| {n} | {held / (trials // 2):.3f} |")


if __name__ == "__main__":
    main()
