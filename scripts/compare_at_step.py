"""Two settings' evaluated return at one env-step, across experiments (not run by CI).

    python scripts/compare_at_step.py --step 901120 --task vanilla \
        docs/results/archive/A/lam-0 docs/results/archive/A1/lam-0

The report compares settings within an experiment, at the end of their runs. This compares
any two archived (or sweep) setting folders at one evaluation, by the report's rule: the mean
difference (second minus first) with Welch's t interval (`dpa_analysis.over_runs.difference`)
and its verdict. A1 uses it for the first block, which A1's runs share with A's: before the
first switch, an A1 run and the A run of the same setting and seed train the same task.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dpa_analysis.over_runs import difference, verdict
from dpa_msgs_py import contract
from dpa_msgs_py.record_log import read_evaluations


def returns_at(setting: Path, step: int, task: str) -> dict[int, float]:
    """seed -> the deterministic evaluation of `task` at env-step `step`, of every run that has one."""
    found = {}
    for run in sorted(setting.glob("seed-*")):
        for e in read_evaluations(run / contract.EVAL_FILE):
            if e.deterministic and e.env_steps == step and e.task == task:
                found[int(run.name.removeprefix("seed-"))] = e.unshaped_return_mean
    return found


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--step", type=int, required=True, help="the evaluation's env-step")
    parser.add_argument("--task", required=True)
    parser.add_argument("first", type=Path, help="a setting folder: <setting>/seed-<n>/eval.jsonl")
    parser.add_argument("second", type=Path)
    args = parser.parse_args()
    groups = [returns_at(folder, args.step, args.task) for folder in (args.first, args.second)]
    for folder, got in zip((args.first, args.second), groups):
        if not got:
            parser.error(
                f"{folder}: no run has a deterministic {args.task} evaluation at env-step {args.step}"
            )
        print(f"{folder}: seeds {sorted(got)}: {', '.join(f'{got[s]:.0f}' for s in sorted(got))}")
    d = difference(list(groups[0].values()), list(groups[1].values()))
    interval = f" [{d.ci_low:+.0f}, {d.ci_high:+.0f}]" if d.ci_low is not None else ""
    print(f"second - first: {d.mean:+.0f}{interval}: {verdict(d, True)}")


if __name__ == "__main__":
    main()
