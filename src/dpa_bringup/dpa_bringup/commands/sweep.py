"""`dpa sweep` (an experiment over settings x seeds) and `dpa progress` (where its runs stand)."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dpa_bringup.commands import Subparsers, default_out, error
from dpa_bringup.config_flags import add_config_flags, given
from dpa_bringup.run_overrides import RunOverrides

# The dpa_sweep fields a flag overrides (the file's `variants` are chosen by name, --variants).
SWEEP_FLAGS = ("seeds", "lambdas", "kl_targets", "references", "in_process")
RUN_FLAGS = ("total_steps", "switch_every")  # every trial's run
RUNNER_FLAGS = ("max_parallel", "ray_address", "serial")


def _sweep(args: argparse.Namespace) -> int:
    from dpa_bringup.sweep import run_sweep
    from dpa_bringup.sweep_config import SweepRunner

    out = args.out or default_out("sweep")
    runner = SweepRunner(**given(args, RUNNER_FLAGS))
    try:
        return run_sweep(
            args.config,
            out,
            given(args, SWEEP_FLAGS),
            RunOverrides(**given(args, RUN_FLAGS)),
            args.variants,
            runner,
        )
    except KeyboardInterrupt as stop:  # finished trials are kept, cut ones resume from their checkpoints
        print(
            f"\ndpa sweep: interrupted ({stop}); go on with the same command and --out {out}", file=sys.stderr
        )
        return 130


def _progress(args: argparse.Namespace) -> int:
    """0: shown; 2: an OUT is neither a sweep's folder nor a run's (nothing in it to show)."""
    from dpa_bringup.run_progress import progress_table, sweep_progress

    for out in args.out:
        runs = sweep_progress(Path(out))
        if not runs:
            return error("progress", f"{out}: no run here (expected a dpa sweep's --out or a run's folder)")
        print(f"## {out}\n\n{progress_table(runs)}")
    return 0


def register(sub: Subparsers) -> None:
    from dpa_bringup.sweep_config import SweepConfig, SweepRunner

    p = sub.add_parser(
        "sweep",
        help="an experiment file over settings x seeds (its dpa_sweep section) as Ray trials; resumes",
    )
    p.add_argument("--config", required=True)
    p.add_argument(
        "--out",
        default=None,
        help="output folder (default runs/sweep-<date>-<time>); an earlier sweep's: finished trials "
        "are skipped, interrupted ones resumed",
    )
    add_config_flags(p, SweepConfig, SWEEP_FLAGS, keep=True)
    p.add_argument(
        "--variants",
        nargs="*",
        default=None,
        metavar="NAME",
        help="only these of the file's variants (by name; none: no variant)",
    )
    add_config_flags(p, RunOverrides, RUN_FLAGS, keep=True)
    add_config_flags(p, SweepRunner, RUNNER_FLAGS, keep=True)
    p.set_defaults(func=_sweep)

    p = sub.add_parser(
        "progress",
        help="where a sweep's runs stand: env-steps, rate, time left, interrupted ones",
        description="Per run of OUT (a dpa sweep's --out, or one run's folder): finished, running "
        "(the pid holding its folder), interrupted (rerun the sweep to resume it) or new (planned, "
        "not started); its env-steps, the rate of the attempt now running, the time it has left at "
        "that rate and how long ago it last wrote. Reads the folders, changes nothing.",
    )
    p.add_argument("out", nargs="+", metavar="OUT", help="a sweep's --out or a run's folder")
    p.set_defaults(func=_progress)
