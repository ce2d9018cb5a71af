"""The scoreboard run: every stream, every detector, one result (the JSON line of `dpa detect-eval`)."""

from __future__ import annotations

import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from dpa_bringup.scoreboard.config import ScoreboardConfig
from dpa_bringup.scoreboard.ground_truth import FlipTruth, TrueFlip
from dpa_bringup.scoreboard.scoring import ChangeScore, FlipScore, score_changes, score_flips
from dpa_bringup.scoreboard.streams import Actor, FlipStream, fresh_learner, random_actor, switch_stream
from dpa_detector.change_detector import ChangeDetector
from dpa_detector.config import DetectorConfig, FlipDetectorConfig
from dpa_detector.detection_session import make_detector
from dpa_detector.flip_detector import FlipDetector
from dpa_msgs_py.records import FlipEvent, StepBatch


def detector_factories(methods: list[str], config: DetectorConfig) -> dict[str, Callable[[], ChangeDetector]]:
    """A fresh-detector maker per method, configured as detector_node would be."""
    return {m: (lambda m=m: make_detector(m, config)) for m in methods}


@dataclass
class StreamResult:
    name: str
    env_steps: int
    switches: list[int]
    changes: dict[str, list[int]]  # method -> env-steps of its events
    labels: dict[str, set[str]]  # method -> task labels it reported
    busy_s: dict[str, float]  # method -> time spent in observe()
    batches: int
    flip_events: list[FlipEvent]
    natural_flips: list[TrueFlip]  # true flips by the sim's pitch and contact flags


def run_stream(
    name: str,
    batches: Iterator[StepBatch],
    switches: list[int],
    detectors: dict[str, ChangeDetector],
    flip_config: FlipDetectorConfig,
) -> StreamResult:
    """Feed every batch to every detector (and the flip detector), in order; collect events."""
    flip_detector, truth = FlipDetector(flip_config), FlipTruth()
    changes: dict[str, list[int]] = {m: [] for m in detectors}
    labels: dict[str, set[str]] = {m: {d.task} for m, d in detectors.items()}
    busy = dict.fromkeys(detectors, 0.0)
    flip_events: list[FlipEvent] = []
    count, env_steps = 0, 0
    for batch in batches:
        for method, detector in detectors.items():
            t0 = time.perf_counter()
            found = detector.observe(batch)
            busy[method] += time.perf_counter() - t0
            changes[method] += [c.env_steps for c in found]
            labels[method].update(c.to_task for c in found)
        flip_events += flip_detector.observe(batch)
        truth.observe(batch)
        count, env_steps = count + 1, batch.env_steps
    return StreamResult(name, env_steps, switches, changes, labels, busy, count, flip_events, truth.finish())


def _fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, float):
        return f"{value:.2f}" if abs(value) < 100 else f"{value:,.0f}"
    return f"{value:,}" if isinstance(value, int) else str(value)


def method_row(score: ChangeScore, busy_s: float, batches: int, labels: int) -> dict:
    return {**score.summary(), "ms_per_batch": 1000 * busy_s / max(batches, 1), "labels": labels}


def print_table(result: dict, out=None) -> None:
    out = out or sys.stdout
    columns = (
        "recall",
        "detected",
        "switches",
        "false_alarms",
        "false_alarms_per_1m",
        "median_delay",
        "max_delay",
        "labels",
        "ms_per_batch",
    )
    header = ("stream", "method") + columns
    rows = [
        (stream, method, *(_fmt(r[c]) for c in columns))
        for stream, per_method in [*result["streams"].items(), ("all", result["methods"])]
        for method, r in per_method.items()
    ]
    widths = [max(len(h), *(len(r[k]) for r in rows)) if rows else len(h) for k, h in enumerate(header)]
    print(
        "task changes (delays in env-steps; a switch is detected by the first event within "
        f"{result['max_delay']:,} env-steps, before the next switch)",
        file=out,
    )
    for r in [header, *rows]:
        print(
            "  ".join(c.rjust(w) if k > 1 else c.ljust(w) for k, (c, w) in enumerate(zip(r, widths))),
            file=out,
        )
    for title, key in (
        ("scripted flips (flip stream)", "flip"),
        ("natural flips (switch streams)", "flip_natural"),
    ):
        f = result[key]
        print(
            f"{title}: {f['flip_events']} flip events for {f['true_flips']} true flips: precision "
            f"{_fmt(f['precision'])}, recall {_fmt(f['recall'])}, median delay "
            f"{_fmt(f['median_delay_steps'])} "
            f"steps; {f['recovery_events']} recovery events for {f['true_recoveries']} true recoveries: "
            f"precision {_fmt(f['recovery_precision'])}, recall {_fmt(f['recovery_recall'])}",
            file=out,
        )


def _streams(
    args: ScoreboardConfig, policy: tuple[Actor, str] | None
) -> list[tuple[str, Callable[[], Iterator[StepBatch]]]]:
    """The streams with known switches: random actions; `policy`'s (an actor and its anchor
    id), when given; a policy learning from scratch, with `learning`."""

    def stream(act: Actor, seed: int) -> Callable[[], Iterator[StepBatch]]:
        return lambda: switch_stream(act, seed, args.num_envs, args.switch_every, args.switches)

    streams = [("random", stream(random_actor(args.seed), args.seed))]
    if policy is not None:
        streams.append(("policy", stream(policy[0], args.seed + 1)))
    if args.learning:
        store = Path(tempfile.mkdtemp(prefix="dpa-detect-eval-anchors-"))
        total = args.switch_every * (args.switches + 1)
        learner = fresh_learner(args.seed + 3, args.num_envs, total, store)
        streams.append(("learning", stream(learner.on_batch, args.seed + 3)))
    return streams


def _score_methods(results: list[StreamResult], methods, max_delay: int) -> tuple[dict, dict]:
    """Each method's row per stream, and pooled over the streams."""
    per_stream, pooled = {}, {}
    for method in methods:
        total, busy, batches, labels = ChangeScore(), 0.0, 0, 0
        for r in results:
            s = score_changes(r.changes[method], r.switches, r.env_steps, max_delay)
            row = method_row(s, r.busy_s[method], r.batches, len(r.labels[method]))
            per_stream.setdefault(r.name, {})[method] = row
            total, busy, batches = total.add(s), busy + r.busy_s[method], batches + r.batches
            labels = max(labels, len(r.labels[method]))
        pooled[method] = method_row(total, busy, batches, labels)
    return per_stream, pooled


def evaluate(
    args: ScoreboardConfig,
    policy: tuple[Actor, str] | None = None,
    note: Callable[[str], None] = lambda text: None,
) -> dict:
    """Run every stream, score every detector; `policy` (an actor and its anchor id) adds that stream."""
    import torch

    args.validate()
    torch.set_num_threads(args.torch_threads)
    t_start = time.monotonic()
    makers = detector_factories(args.methods, args.detector)
    switches = [args.switch_every * (j + 1) for j in range(args.switches)]
    flip_config = args.detector.flip
    results = []
    for name, make_stream in _streams(args, policy):
        detectors = {m: make() for m, make in makers.items()}
        results.append(run_stream(name, make_stream(), switches, detectors, flip_config))
        note(
            f"detect-eval: {name} stream done ({results[-1].env_steps:,} env-steps, "
            f"{time.monotonic() - t_start:.0f} s)"
        )
    per_stream, pooled = _score_methods(results, makers, args.max_delay)
    natural = FlipScore()
    for r in results:
        natural = natural.add(score_flips(r.flip_events, r.natural_flips, flip_config.recover_steps))

    scripted, flip_env_steps = FlipScore(), 0
    if args.flip_steps > 0:
        stream = FlipStream(args.seed + 2, args.num_envs, args.flip_steps)
        r = run_stream("flip", stream.batches(), [], {}, flip_config)
        scripted = score_flips(r.flip_events, stream.flips, flip_config.recover_steps, stream.blips)
        flip_env_steps = r.env_steps
    return {
        "bench": "detect",
        "methods": pooled,
        "flip": scripted.summary(),
        "env_steps": sum(r.env_steps for r in results),
        "switches": len(switches) * len(results),
        "switch_every": args.switch_every,
        "max_delay": args.max_delay,
        "num_envs": args.num_envs,
        "seed": args.seed,
        "anchor": policy[1] if policy is not None else None,
        "streams": per_stream,
        "flip_natural": natural.summary(),
        "flip_stream_env_steps": flip_env_steps,
        "wall_s": round(time.monotonic() - t_start, 1),
    }
