"""Record a training run's step stream once, then replay detectors over it (not run by CI).

    python scripts/detector_probe.py record --config config/experiments/a_vanilla_bigleg.yaml \
        --seed 2 --switch-every 150000 --total-steps 750000 --out /work/runs/probeE
    python scripts/detector_probe.py replay /work/runs/probeE [--set match_z=3 ...]

`record` trains with the oracle's labels (the policy the detector will watch improves as in
a real run; no evaluation) and saves every batch the dynamics detector reads to OUT
(`dpa_detector.recorded_stream`; `dpa train --record-stream OUT` saves a real run's). `replay` feeds the
saved stream to a fresh dynamics detector (its config's defaults, or `--set` overrides) and
prints every decision it took after an alarm: the misfit of the confirm window under each
task model, and what it concluded. Then the scores: each switch caught (delay), false
alarms, and whether each return to a body got that body's first label back.

Replaying is the cheap way to develop a detector: minutes, not a new training run. A rule
tuned on a recorded stream must then be judged on runs it was not tuned on.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dpa_bringup.run_plan import RunOverrides, load_plan
from dpa_detector.config import DynamicsDetectorConfig, dynamics_options
from dpa_detector.dynamics_detector import DynamicsResidualDetector
from dpa_detector.recorded_stream import StreamError, StreamWriter, read_stream

MIN_BLOCK_STEPS = 20_000  # a block shorter than this at the stream's end is not scored


def record(args: argparse.Namespace) -> None:
    from dpa_learner.continual_learner import ContinualLearner
    from dpa_sim.sim_session import SimSession

    over = RunOverrides(
        seed=args.seed, total_steps=args.total_steps, switch_every=args.switch_every, anchor_lambda=args.lam
    )
    plan = load_plan(args.config, over)
    sim_cfg, learner_cfg = plan.sim, plan.learner
    learner_cfg.eval_every = 0
    out = Path(args.out)
    writer = StreamWriter(out, list(sim_cfg.tasks))
    session = SimSession(sim_cfg)
    learner = ContinualLearner(
        learner_cfg, session.current.batch.shape, out / "anchors", on_metrics=print_row
    )
    batch = session.current.batch
    while not learner.done:
        writer.add(batch)
        batch = session.step(learner.act(batch), during=learner.digest).batch
    writer.close()


def print_row(stats) -> None:
    if stats.update % 20 == 0:
        print(f"{stats.env_steps:>8} {stats.task:>8} return {stats.episode_return_mean}", flush=True)


def replay(args: argparse.Namespace, options: DynamicsDetectorConfig) -> None:
    import torch

    torch.set_num_threads(1)  # as detector_node: one core, reproducible
    detector = DynamicsResidualDetector(options)
    blocks: list[tuple[int, str]] = []  # (env-steps, body) where each body's block starts
    changes: list[tuple[int, str]] = []  # (env-steps, label) of each reported change
    batch = None
    for batch in read_stream(Path(args.folder), args.chunks):
        if not blocks or batch.task != blocks[-1][1]:
            blocks.append((0 if not blocks else batch.env_steps, batch.task))
        reported = detector.observe(batch)
        changes += [(batch.env_steps, c.to_task) for c in reported]
        for decision in detector.pop_decisions():
            print(f"{decision.describe()}  [body {batch.task}]")
    if batch is not None:
        scores(blocks, changes, batch.env_steps)


def scores(blocks: list[tuple[int, str]], changes: list[tuple[int, str]], last_env_steps: int) -> None:
    """Per block of a body: the delay of its first change, the changes beyond it, its label;
    whether a return to a body got that body's first label back, and whether a body seen for
    the first time got a label no other body had. A last block too short
    for a decision (the stream ended just after its switch) is left out."""
    label, label_of_body = "task_0", {}
    returns = got_back = new_bodies = new_labels = 0
    if len(blocks) > 1 and last_env_steps - blocks[-1][0] < MIN_BLOCK_STEPS:
        blocks = blocks[:-1]
    for i, (start, body) in enumerate(blocks):
        end = blocks[i + 1][0] if i + 1 < len(blocks) else float("inf")
        inside = [c for c in changes if start <= c[0] < end]
        label = inside[-1][1] if inside else label
        delay = inside[0][0] - start if inside and i else None
        extra = len(inside) - (1 if i and inside else 0)
        if body in label_of_body:
            returns += 1
            got_back += label == label_of_body[body]
        elif i:  # a body not seen before must not be taken for one that was
            new_bodies += 1
            new_labels += label not in label_of_body.values()
        label_of_body.setdefault(body, label)
        print(f"block {i}: from env-step {start}, body {body}: label {label}, delay {delay}, extra {extra}")
    print(f"returns to a known body given its first label back: {got_back} of {returns}")
    print(f"new bodies given a label of their own: {new_labels} of {new_bodies}")


def main() -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    sub = parser.add_subparsers(dest="command", required=True)
    p = sub.add_parser("record")
    p.add_argument("--config", required=True)
    p.add_argument("--seed", type=int, default=2)
    p.add_argument("--switch-every", type=int, default=150_000)
    p.add_argument("--total-steps", type=int, default=750_000)
    p.add_argument("--lam", type=float, default=None, help="the anchor's lambda (default: the config's)")
    p.add_argument("--out", required=True)
    p = sub.add_parser("replay")
    p.add_argument("folder")
    p.add_argument("--set", nargs="*", default=[], help="dynamics detector options, name=value")
    p.add_argument("--chunks", type=int, default=0, help="replay only the first N chunks (0: all)")
    args = parser.parse_args()
    if args.command == "record":
        record(args)
        return
    try:
        options = dynamics_options(args.set)
    except ValueError as exc:  # ConfigError too: an unknown name, a wrong type, a bad value
        p.error(f"--set: {exc}")
    try:
        replay(args, options)
    except StreamError as exc:  # not a recorded stream, or a corrupt chunk: the reason, no traceback
        raise SystemExit(f"detector_probe.py replay: {exc}") from exc


if __name__ == "__main__":
    main()
