"""`dpa detect-eval`: the task-change and flip detectors scored on streams with known switches."""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from dpa_bringup.commands import Subparsers, error
from dpa_bringup.config_flags import add_config_flags, given
from dpa_bringup.scoreboard.config import ScoreboardConfig

FLAGS = ("seed", "switch_every", "switches", "num_envs", "max_delay", "learning", "methods", "flip_steps")
FLAGS += ("torch_threads",)


def _detect_eval(args: argparse.Namespace) -> int:
    from dpa_bringup.scoreboard.evaluate import evaluate, print_table
    from dpa_bringup.scoreboard.streams import policy_actor
    from dpa_detector.config import load_detector_config
    from dpa_learner.anchor_store import AnchorStoreError
    from dpa_msgs_py.params import ConfigError

    try:
        config = ScoreboardConfig(**given(args, FLAGS), detector=load_detector_config(args.config))
        config.validate()
        if args.anchors is not None and not (Path(args.anchors) / "index.json").is_file():
            raise ValueError(f"--anchors {args.anchors}: not an anchor store (no index.json)")
        policy = policy_actor(Path(args.anchors), config.seed) if args.anchors is not None else None
    except (ConfigError, ValueError, AnchorStoreError) as err:  # e.g. no anchors, or an unusable weight file
        return error("detect-eval", err)

    def note(text: str) -> None:  # progress, on stderr: stdout keeps the table and the JSON line
        if not args.quiet:
            print(text, file=sys.stderr, flush=True)

    result = evaluate(config, policy, note)
    if not args.quiet:
        print_table(result)
    print(json.dumps(result), flush=True)
    return 0


def register(sub: Subparsers) -> None:
    p = sub.add_parser(
        "detect-eval",
        help="score the detectors on streams with known switches",
        description="The task-change and flip detectors scored on streams with known switches "
        "(see dpa_bringup.scoreboard).",
    )
    add_config_flags(p, ScoreboardConfig, FLAGS)
    p.add_argument(
        "--anchors", default=None, help="anchor store folder: adds a stream acted by its best anchor"
    )
    p.add_argument(
        "--config",
        default=None,
        help="detector parameters: the dpa_detector section of this file "
        "(e.g. config/detector.yaml; default: the built-in defaults)",
    )
    p.add_argument("--quiet", action="store_true", help="print only the JSON line")
    p.set_defaults(func=_detect_eval)
