"""`dpa train`: a continual-learning run from an experiment file, in-process or through the nodes."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dpa_bringup.commands import Subparsers, error
from dpa_bringup.config_flags import add_config_flags, given
from dpa_bringup.run_overrides import RunOverrides


def _train(args: argparse.Namespace) -> int:
    from dpa_bringup.run_plan import load_plan
    from dpa_bringup.train import train_in_process, train_with_ros
    from dpa_msgs_py.params import ConfigError

    if args.ros and args.resume:
        return error("train", "--resume goes on with in-process runs only (not --ros)")
    if args.record_stream and (args.ros or args.resume):
        return error(
            "train", "--record-stream records an in-process run from its start (not --ros, --resume)"
        )
    try:
        plan = load_plan(args.config, RunOverrides(**given(args, RunOverrides.FLAGS)))
    except (ConfigError, ValueError) as err:
        return error("train", err)
    out, progress = Path(args.out), not args.quiet
    if args.ros:
        return train_with_ros(plan, out, progress)
    stream = Path(args.record_stream) if args.record_stream else None
    try:
        return train_in_process(plan, out, progress, resume=args.resume, record_stream=stream)
    except KeyboardInterrupt:  # the run's checkpoint is whole (written atomically): say how to go on
        config = f"--config {args.config} " if args.config else ""
        print(
            f"\ndpa train: interrupted; go on with: dpa train {config}--out {args.out} --resume",
            file=sys.stderr,
        )
        return 130


def register(sub: Subparsers) -> None:
    p = sub.add_parser("train", help="a continual-learning run from a config; writes DIR/metrics.jsonl")
    p.add_argument(
        "--config", default=None, help="experiment or ROS parameter file (sections dpa_sim, dpa_learner, ...)"
    )
    add_config_flags(p, RunOverrides, RunOverrides.FLAGS, keep=True)
    p.add_argument("--out", default="runs/train", help="output folder")
    p.add_argument(
        "--ros", action="store_true", help="through sim_node + learner_node processes on their own domain"
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="go on with the interrupted run in --out from its last checkpoint (same numbers as unbroken)",
    )
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.add_argument(
        "--record-stream",
        default=None,
        metavar="DIR",
        help="also save every step batch to DIR (a new folder) for replaying detectors over "
        "(scripts/detector_probe.py replay DIR); the numbers are those of the run without it",
    )
    p.set_defaults(func=_train)
