"""Decide a run's logged alarms again with the dynamics detector's rule (not run by CI).

    python scripts/redecide_alarms.py RUN/alarms.jsonl ... [--set strict_takeover=false ...]

Every row of alarms.jsonl holds an alarm's evidence (the confirm window's misfit under each
task model, and on the batches before) and what the run's detector made of it. This takes
each row through `DynamicsResidualDetector.judge` with the shipped thresholds (or `--set`
overrides) and says whether it gives the logged outcome, and which rows come out otherwise
with the overrides: what a rule would have changed in a run, without running it again.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from dpa_detector.config import dynamics_options
from dpa_detector.dynamics_detector import DynamicsResidualDetector


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("alarms", nargs="+", type=Path, help="alarms.jsonl files")
    parser.add_argument("--logged", nargs="*", default=[], metavar="NAME=VALUE", help="the runs' own options")
    parser.add_argument("--set", nargs="*", default=[], metavar="NAME=VALUE", help="the rule to compare")
    args = parser.parse_args()

    try:
        logged = DynamicsResidualDetector(dynamics_options(args.logged))
        other = DynamicsResidualDetector(dynamics_options(args.logged + args.set))
    except ValueError as exc:  # ConfigError too: an unknown name, a wrong type, a bad value
        parser.error(str(exc))
    for path in args.alarms:
        rows = [json.loads(line) for line in path.read_text().splitlines() if line.strip()]
        again = [logged.judge(r["task"], r["misfits"], r["misfits_before"])[0] for r in rows]
        changed = [
            f"{r['env_steps']:,}: {was} -> {now}"
            for r, was in zip(rows, again)
            if (now := other.judge(r["task"], r["misfits"], r["misfits_before"])[0]) != was
        ]
        reproduced = sum(a == r["outcome"] for a, r in zip(again, rows))
        print(
            f"{path}: {len(rows)} decisions, {reproduced} as logged; "
            f"otherwise with {' '.join(args.set)}: {'; '.join(changed) or 'none'}"
        )


if __name__ == "__main__":
    main()
