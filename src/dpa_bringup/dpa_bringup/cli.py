"""The `dpa` command: DPA-ROS for machines with or without the ros2 command-line tools.

    dpa run                  the main job: DPA (config/experiments/default.yaml) and plain PPO side by side
    dpa up --config FILE     an experiment: every node as a process, a bag and a report at the end
    dpa demo                 the sim alone, free-running, with one task switch by service
    dpa sim [--ros-args ..]  sim_node (same as `ros2 run dpa_sim sim_node`)
    dpa task NAME            switch the sim's task (calls /dpa_sim/set_task/NAME)
    dpa events               print task-change and flip events as they come
    dpa train [flags]        a continual-learning run (in-process, or --ros through the nodes)
    dpa sweep --config FILE  an experiment over settings x seeds, with a summary across runs
    dpa progress OUT [..]    where a sweep's runs stand: env-steps, rate, time left, stale ones
    dpa analyse BAG [..]     plots and tables from recorded runs
    dpa archive SWEEP ARCHIVE a sweep's finished runs (kB each) into an archive for the repo
    dpa recheck ARCHIVE [..] rerun archived cells for their first env-steps: the same numbers?
    dpa report NAME=DIR[=CFG] the results report from sweep folders (docs/results)
    dpa detect-eval [flags]  the task-change and flip detectors' scoreboard
    dpa bench [NAME ...]     benchmarks; one JSON line each

Each sub-command lives in a module of `dpa_bringup.commands`, which registers its parser.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from dpa_bringup.commands import MODULES
from dpa_runtime.sigint import take_sigint


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="dpa", description="DPA-ROS: continual RL with Dynamic Policy Anchoring on ROS 2."
    )
    sub = parser.add_subparsers(dest="command", required=True)
    for name in MODULES:
        importlib.import_module(f"dpa_bringup.commands.{name}").register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    take_sigint()  # Ctrl-C stops `dpa up`, `dpa sweep`, ... cleanly, even when started in the background
    parser = build_parser()
    args, extra = parser.parse_known_args(sys.argv[1:] if argv is None else argv)
    if getattr(args, "takes_ros_args", False):
        args.ros_args = extra
    elif extra:
        parser.error(f"unrecognized arguments: {' '.join(extra)}")
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
