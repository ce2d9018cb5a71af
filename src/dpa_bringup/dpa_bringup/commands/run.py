"""`dpa run` (the main job: DPA through the nodes, plain PPO beside it) and `dpa up` (an
experiment file): every node as a process."""

from __future__ import annotations

import argparse

from dpa_bringup.commands import Subparsers, default_out, error


def _run(args: argparse.Namespace) -> int:
    from dpa_bringup.main_job import run_main_job
    from dpa_bringup.shipped_config import DEFAULT_EXPERIMENT, shipped_config

    return run_main_job(args.config or shipped_config(DEFAULT_EXPERIMENT), args.out or default_out("default"))


def _up(args: argparse.Namespace) -> int:
    from dpa_bringup.up import run_up

    if args.resume:
        if args.config or args.out:
            return error("up", "--resume OUT takes neither --config nor --out: the run's folder has both")
        return run_up(None, args.resume, resume=True)
    if not args.config:
        return error("up", "--config is needed (or --resume OUT)")
    return run_up(args.config, args.out or default_out("up"))


def register(sub: Subparsers) -> None:
    p = sub.add_parser(
        "run", help="the main job: DPA (the default experiment, as nodes) and plain PPO side by side"
    )
    p.add_argument(
        "--config",
        default=None,
        help="another experiment file, run the same way (default: the default experiment)",
    )
    p.add_argument("--out", default=None, help="output folder (default runs/default-<date>-<time>)")
    p.set_defaults(func=_run)

    p = sub.add_parser("up", help="run an experiment file: sim, learner, detector, recorder as processes")
    p.add_argument(
        "--config", default=None, help="experiment file (sections dpa_up, dpa_sim, dpa_learner, ...)"
    )
    p.add_argument("--out", default=None, help="output folder (default runs/up-<date>-<time>)")
    p.add_argument(
        "--resume",
        default=None,
        metavar="OUT",
        help="go on with the stopped or crashed run in OUT to its end",
    )
    p.set_defaults(func=_up)
