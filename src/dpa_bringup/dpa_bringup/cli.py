"""The `dpa` command: DPA-ROS for machines with or without the ros2 command-line tools.

    dpa run                  the main job: the default experiment (config/experiments/default.yaml)
    dpa up --config FILE     an experiment: every node as a process, a bag and a report at the end
    dpa demo                 the sim alone, free-running, with one task switch by service
    dpa sim [--ros-args ..]  sim_node (same as `ros2 run dpa_sim sim_node`)
    dpa task NAME            switch the sim's task (calls /dpa_sim/set_task/NAME)
    dpa events               print task-change and flip events as they come
    dpa train [flags]        a continual-learning run (in-process, or --ros through the nodes)
    dpa sweep --config FILE  an experiment over seeds x lambdas, with a summary across runs
    dpa analyse BAG [..]     plots and tables from recorded runs
    dpa detect-eval [flags]  the task-change and flip detectors' scoreboard
    dpa bench [NAME ...]     benchmarks; one JSON line each
"""

from __future__ import annotations

import argparse
import json
import os
import sys


DEFAULT_EXPERIMENT = "experiments/default.yaml"


def installed_config(name: str) -> str:
    """A parameter file of config/, as installed with dpa_bringup (share/dpa_bringup/config)."""
    from ament_index_python.packages import get_package_share_directory

    return os.path.join(get_package_share_directory("dpa_bringup"), "config", name)


def _default_out(prefix: str) -> str:
    import time

    return os.path.join("runs", time.strftime(f"{prefix}-%Y%m%d-%H%M%S"))


def _cmd_run(args: argparse.Namespace) -> int:
    from dpa_bringup.up import run_up

    return run_up(installed_config(DEFAULT_EXPERIMENT), args.out or _default_out("default"))


def _cmd_up(args: argparse.Namespace) -> int:
    from dpa_bringup.up import run_up

    return run_up(args.config, args.out or _default_out("up"))


def _cmd_demo(args: argparse.Namespace) -> int:
    from dpa_bringup.demo import DemoConfig, run_demo

    return run_demo(DemoConfig(seed=args.seed))


def _run_sim_node(ros_args: list[str]) -> int:
    from dpa_sim.sim_node import main as sim_main

    return sim_main(["sim_node", *ros_args])


def _cmd_sim(args: argparse.Namespace) -> int:
    return _run_sim_node(args.ros_args)


def _domain_from_env() -> int | None:
    value = os.environ.get("ROS_DOMAIN_ID")
    return int(value) if value else None


def _cmd_task(args: argparse.Namespace) -> int:
    from dpa_bringup.graph_client import GraphClient
    from dpa_msgs_py.contract import check_task_name, set_task_service

    try:
        service = set_task_service(check_task_name(args.name))
    except ValueError as err:
        print(f"dpa task: {err}", file=sys.stderr)
        return 2
    with GraphClient("dpa_task", domain_id=_domain_from_env()) as client:
        try:
            reply = client.call_trigger(service, timeout=args.timeout)
        except TimeoutError as err:
            print(f"dpa task: {err}", file=sys.stderr)
            return 1
    print(reply.message)
    return 0 if reply.success else 1


def _cmd_events(args: argparse.Namespace) -> int:
    from dpa_bringup.event_watch import watch_events

    try:
        watch_events(_domain_from_env(), count=args.count, timeout_s=args.timeout, as_json=args.json)
    except KeyboardInterrupt:
        pass
    return 0


def _cmd_train(args: argparse.Namespace) -> int:
    from pathlib import Path

    from dpa_bringup.train import TrainOverrides, load_run_config, train_in_process, train_with_ros
    from dpa_detector.config import load_detector_config
    from dpa_msgs_py.params import ConfigError

    try:
        sim_cfg, learner_cfg = load_run_config(args.config, TrainOverrides(
            seed=args.seed, total_steps=args.total_steps, switch_every=args.switch_every,
            anchor_lambda=args.anchor_lambda, anchor_tau=args.anchor_tau))
        # The file's dpa_detector section configures the detector an unsupervised run follows.
        detector_cfg = load_detector_config(args.config) if learner_cfg.task_source == "detector" else None
    except (ConfigError, ValueError) as err:
        print(f"dpa train: {err}", file=sys.stderr)
        return 2
    run = train_with_ros if args.ros else train_in_process
    return run(sim_cfg, learner_cfg, Path(args.out), progress=not args.quiet, detector_cfg=detector_cfg)


def _cmd_sweep(args: argparse.Namespace) -> int:
    from dpa_bringup.sweep import run_sweep

    return run_sweep(args.config, args.out or _default_out("sweep"), args.seeds, args.lambdas,
                     args.total_steps, args.switch_every)


# Commands with a parser of their own: everything after the name is theirs.
def _delegated(module: str):
    def run(argv: list[str]) -> int:
        import importlib

        return importlib.import_module(module).main(argv)

    return run


DELEGATED = {"analyse": _delegated("dpa_bringup.analysis"), "detect-eval": _delegated("dpa_bringup.detect_eval")}

BENCHES = ("sim", "train", "detect")  # `make bench`; `quality` (~30 min) only when named


def _cmd_bench(args: argparse.Namespace) -> int:
    unknown = [n for n in args.names if n not in (*BENCHES, "quality")]
    if unknown:
        print(f"dpa bench: unknown benchmark {unknown}; known: {list(BENCHES)}", file=sys.stderr)
        return 2
    for name in args.names or BENCHES:
        if name == "sim":
            from dpa_bringup.bench_sim import run

            print(json.dumps(run(seconds=args.seconds)), flush=True)
        elif name == "train":
            from dpa_bringup.bench_train import DEFAULT_CONFIG, run as run_train

            print(json.dumps(run_train(args.config or DEFAULT_CONFIG, args.train_steps)), flush=True)
        elif name == "detect":
            from dpa_bringup.detect_eval import main as detect_eval

            detect_eval(["--quiet"])  # prints its JSON line
        elif name == "quality":
            from dpa_bringup.bench_quality import run as run_quality

            print(json.dumps(run_quality(args.config or "config/learner.yaml", args.seeds)), flush=True)
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="dpa", description="DPA-ROS: continual RL with Dynamic Policy Anchoring on ROS 2.")
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    p = sub.add_parser("run", help="the main job: the default experiment (~5 min), then its bag, plots and table")
    p.add_argument("--out", default=None, help="output folder (default runs/default-<date>-<time>)")
    p.set_defaults(func=_cmd_run)

    p = sub.add_parser("up", help="run an experiment file: sim, learner, detector, recorder as processes")
    p.add_argument("--config", required=True, help="experiment file (sections dpa_up, dpa_sim, dpa_learner, ...)")
    p.add_argument("--out", default=None, help="output folder (default runs/up-<date>-<time>)")
    p.set_defaults(func=_cmd_up)

    p = sub.add_parser("demo", help="the sim alone, free-running with random actions, one task switch by service")
    p.add_argument("--seed", type=int, default=0)
    p.set_defaults(func=_cmd_demo)

    p = sub.add_parser("sim", help="run sim_node (arguments after it go to ROS, e.g. --ros-args -p num_envs:=4)")
    p.add_argument("ros_args", nargs=argparse.REMAINDER)
    p.set_defaults(func=_cmd_sim)

    p = sub.add_parser("task", help="switch the sim's task via /dpa_sim/set_task/NAME (uses ROS_DOMAIN_ID)")
    p.add_argument("name")
    p.add_argument("--timeout", type=float, default=10.0)
    p.set_defaults(func=_cmd_task)

    p = sub.add_parser("events", help="print /dpa/task_change and /dpa/flip events as they come (uses ROS_DOMAIN_ID)")
    p.add_argument("--count", type=int, default=0, help="stop after this many events (0: run until Ctrl-C)")
    p.add_argument("--timeout", type=float, default=0.0, help="stop after this many seconds (0: no limit)")
    p.add_argument("--json", action="store_true", help="one JSON object per event")
    p.set_defaults(func=_cmd_events)

    p = sub.add_parser("train", help="a continual-learning run from a config; writes DIR/metrics.jsonl")
    p.add_argument("--config", default=None, help="ROS parameter file with dpa_learner (and dpa_sim) sections")
    p.add_argument("--seed", type=int, default=None)
    p.add_argument("--total-steps", type=int, default=None)
    p.add_argument("--switch-every", type=int, default=None, help="env-steps between task switches (0: never)")
    p.add_argument("--anchor-lambda", type=float, default=None)
    p.add_argument("--anchor-tau", type=float, default=None, help="good-policy threshold for every task")
    p.add_argument("--out", default="runs/train", help="output folder")
    p.add_argument("--ros", action="store_true", help="through sim_node + learner_node processes on their own domain")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    p.set_defaults(func=_cmd_train)

    p = sub.add_parser("sweep", help="an experiment file over seeds x lambdas (its dpa_sweep section), one dpa up each")
    p.add_argument("--config", required=True)
    p.add_argument("--out", default=None, help="output folder (default runs/sweep-<date>-<time>)")
    p.add_argument("--seeds", type=int, nargs="+", default=None)
    p.add_argument("--lambdas", type=float, nargs="+", default=None)
    p.add_argument("--total-steps", type=int, default=None, help="override every run's length")
    p.add_argument("--switch-every", type=int, default=None)
    p.set_defaults(func=_cmd_sweep)

    for name, text in (("analyse", "plots and tables (PNG, Markdown, JSON) from recorded bags; see dpa analyse -h"),
                       ("detect-eval", "score the detectors on streams with known switches; see dpa detect-eval -h")):
        p = sub.add_parser(name, help=text, add_help=False)
        p.add_argument("args", nargs=argparse.REMAINDER)

    p = sub.add_parser("bench", help=f"run benchmarks ({', '.join(BENCHES)}; quality when named); one JSON line each")
    p.add_argument("names", nargs="*", metavar="NAME")
    p.add_argument("--seconds", type=float, default=2.0, help="length of each timed measurement (sim)")
    p.add_argument("--config", default=None, help="run config of the train and quality benchmarks (default: "
                   "config/experiments/paper_halfcheetah.yaml for train, config/learner.yaml for quality)")
    p.add_argument("--train-steps", type=int, default=65_536, help="env-steps of each train benchmark run")
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3], help="seeds of the quality benchmark")
    p.set_defaults(func=_cmd_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["sim"] and argv[1:2] != ["-h"] and argv[1:2] != ["--help"]:
        # argparse cannot pass on `--ros-args -p ...` untouched; they all belong to the node
        return _run_sim_node(argv[1:])
    if argv[:1] and argv[0] in DELEGATED:
        return int(DELEGATED[argv[0]](argv[1:]) or 0)
    args = build_parser().parse_args(argv)
    return int(args.func(args) or 0)


if __name__ == "__main__":
    sys.exit(main())
