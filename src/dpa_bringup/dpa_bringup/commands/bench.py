"""`dpa bench [NAME ...]`: the benchmarks, one JSON line each (`make bench` runs the first five)."""

from __future__ import annotations

import argparse
import importlib
import json
from collections.abc import Callable

from dpa_bringup.commands import Subparsers, error
from dpa_bringup.shipped_config import PAPER_EXPERIMENT, QUALITY_CONFIG, shipped_config


def _bench(name: str):
    return importlib.import_module(f"dpa_bringup.bench.{name}")  # torch, MuJoCo: when it runs


def _config(args: argparse.Namespace, shipped: str) -> str:
    return args.config or shipped_config(shipped)


def _detect(args: argparse.Namespace) -> dict:
    from dpa_bringup.scoreboard.config import ScoreboardConfig
    from dpa_bringup.scoreboard.evaluate import evaluate

    return evaluate(ScoreboardConfig())


# Each benchmark: what it runs with the command's flags.
BENCHES: dict[str, Callable[[argparse.Namespace], dict]] = {
    "sim": lambda args: _bench("sim").run(seconds=args.seconds),
    "train": lambda args: _bench("train").run(_config(args, PAPER_EXPERIMENT), args.train_steps),
    "update": lambda args: _bench("update").run(_config(args, PAPER_EXPERIMENT)),
    "kernels": lambda args: _bench("kernels").run(_config(args, PAPER_EXPERIMENT), args.train_steps),
    "detect": _detect,
    "quality": lambda args: _bench("quality").run(_config(args, QUALITY_CONFIG), args.seeds),
}
BY_DEFAULT = ("sim", "train", "update", "kernels", "detect")  # quality (~30 min) only when named


def _run(args: argparse.Namespace) -> int:
    unknown = [n for n in args.names if n not in BENCHES]
    if unknown:
        return error("bench", f"unknown benchmark {unknown}; known: {list(BENCHES)}")
    for name in args.names or BY_DEFAULT:
        print(json.dumps(BENCHES[name](args)), flush=True)
    return 0


def register(sub: Subparsers) -> None:
    p = sub.add_parser(
        "bench", help=f"run benchmarks ({', '.join(BY_DEFAULT)}; quality when named); one JSON line each"
    )
    p.add_argument("names", nargs="*", metavar="NAME")
    p.add_argument("--seconds", type=float, default=2.0, help="length of each timed measurement (sim)")
    p.add_argument(
        "--config",
        default=None,
        help="run config of the train, update, kernels and quality benchmarks (default: "
        f"the shipped {PAPER_EXPERIMENT} for train, update and kernels, {QUALITY_CONFIG} for quality)",
    )
    p.add_argument(
        "--train-steps", type=int, default=65_536, help="env-steps of each train and kernels benchmark run"
    )
    p.add_argument("--seeds", type=int, nargs="+", default=[1, 2, 3], help="seeds of the quality benchmark")
    p.set_defaults(func=_run)
