"""`dpa detect-eval`: the task-change and flip detectors scored on streams with known switches.

Streams (MuJoCo, no ROS; seeded, so the same seed gives the same numbers):
* `random`: N cheetahs under uniform random actions, starting on `vanilla` and switching
  vanilla -> bigleg -> vanilla ... every `switch_every` env-steps, `switches` times (the sim's
  own switch: every episode is cut and every env reset);
* `policy` (with `--anchors DIR`): the same, acted by the best anchor of that store (highest
  score), sampling from its Gaussian with its own observation normaliser, as the learner acts;
* `learning` (with `--learning`): the same switches, acted by a PPO learner (the built-in
  defaults of config/learner.yaml: DPA with lambda 1, oracle task labels) that trains from
  scratch on the stream it acts in, so the detectors face a policy that keeps changing, from
  random-like at the start to running well (slow: PPO updates every 2048 env-steps);
* `flip`: gentle random actions (x `GENTLE_ACTIONS`: no cheetah flips by itself) on
  `vanilla`, where at seeded random times (about every `FLIP_EVERY` steps per env) an env is
  turned onto its back and, `FLIP_HOLD` steps later, set upright again: flips and
  recoveries at known times. Only the flip detector sees it: turning a body over by hand
  is no task change.

Every task-change detector sees the same batches of the switch streams in one pass; the
flip detector sees every stream.

Task changes. The switch at env-step T is the batch stepped with the switch (its `obs` are
the new body's, so the first new transition ends at T + N). A switch is *detected* when a
detector's first event after T comes no later than min(T + max_delay, next switch); the
delay is that event's env-step minus T. Every other event (before the first switch, a
second one after a switch, one past the window) is a false alarm. Reported: recall,
false alarms per 1M env-steps (of the switch streams), median and max delay (env-steps),
and `labels`: the most task labels a detector used in one stream (2: it told the bodies
apart and recognised each return; more: false alarms or returns taken for new tasks).

Flips, two ground truths, both fixed whatever the flip detector's settings:
* scripted (the `flip` stream; the JSON's "flip"): a true flip is a scripted one that lasted
  at least `TRUTH_MIN_STEPS` steps; shorter ones are too brief to call either way, and an
  event near one is not judged. A true flip ended by the script expects a recovery.
* natural (the switch streams; "flip_natural"; random actions flip vanilla cheetahs often):
  a true flip is a run of at least `TRUTH_MIN_STEPS` steps of one episode with the torso
  upside down (|pitch| > pi/2) during which head or torso touched the floor; it expects a
  recovery when it ends with the torso coming up rather than with the episode.
A FLIP event matches the true flip of its env that spans its step, with `TOLERANCE` steps of
slack either side (only the first match counts; any other FLIP event is false); a RECOVERY
matches the end of a true flip within `TOLERANCE` steps (+ `recover_steps`).
precision = matching events / judged events, recall = true flips matched / true flips.
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import tempfile
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from dpa_detector.change_detector import ChangeDetector
from dpa_detector.config import METHODS, DetectorConfig, load_detector_config
from dpa_detector.detection_session import make_detector
from dpa_detector.flip_detector import FlipDetector, FlipDetectorConfig
from dpa_detector.scoring import match_switches
from dpa_msgs_py.params import ConfigError
from dpa_msgs_py.records import FLIP, RECOVERY, FlipEvent, StepBatch
from dpa_sim.cheetah_batch import CheetahBatch
from dpa_sim.morphology import PRESETS

TASKS = ("vanilla", "bigleg")
TRUTH_MIN_STEPS = 10      # steps upside down that make a true flip
TOLERANCE = 20            # steps of slack when matching flip events to true flips
FLIP_EVERY = 150          # flip stream: mean steps between scripted flips of one env
FLIP_HOLD = (2, 200)      # flip stream: steps a scripted flip lasts (uniform, inclusive)
FLIP_REST = 40            # flip stream: steps an env stays upright after a scripted flip before the next
GENTLE_ACTIONS = 0.5      # flip stream: random actions scaled so that no cheetah flips by itself

Actor = Callable[[StepBatch], np.ndarray]  # a batch in, one action row per env out


# --- detectors ------------------------------------------------------------------------------

def detector_factories(methods: list[str], config: DetectorConfig) -> dict[str, Callable[[], ChangeDetector]]:
    """A fresh-detector maker per method, configured as detector_node would be."""
    return {m: (lambda m=m: make_detector(m, config)) for m in methods}


# --- streams --------------------------------------------------------------------------------

def random_actor(seed: int, act_dim: int = 6) -> Actor:
    rng = np.random.default_rng(seed)
    return lambda batch: rng.uniform(-1.0, 1.0, size=(batch.num_envs, act_dim))


def policy_actor(anchors: Path, seed: int) -> tuple[Actor, str]:
    """Act like the learner with the best anchor of a store: sample, then clip to [-1, 1]."""
    import torch

    from dpa_learner.anchor_store import AnchorStore

    store = AnchorStore(anchors)
    best = max(store.list(), key=lambda e: e.score, default=None)
    if best is None:
        raise ValueError(f"anchor store {anchors} holds no anchors")
    policy = store.get(best.id).policy
    generator = torch.Generator().manual_seed(seed)
    return (lambda batch: np.clip(policy.act(batch.obs, generator)[0], -1.0, 1.0).astype(np.float64)), best.id


def fresh_learner(seed: int, num_envs: int, total_env_steps: int, store_dir: Path):
    """A ContinualLearner (LearnerConfig's defaults, oracle task labels): as an actor
    (`.on_batch`) it learns from every batch it answers, as in `dpa train`; its anchors go to
    `store_dir`."""
    from dpa_learner.config import LearnerConfig
    from dpa_learner.continual_learner import ContinualLearner

    config = LearnerConfig()
    config.total_env_steps = total_env_steps
    config.ppo.seed = seed
    return ContinualLearner(config, num_envs, store_dir)


def switch_stream(actor: Actor, seed: int, num_envs: int, switch_every: int, switches: int) -> Iterator[StepBatch]:
    """vanilla, bigleg, vanilla, ...: a switch every `switch_every` env-steps, `switches` times."""
    sim = CheetahBatch(PRESETS[TASKS[0]], num_envs=num_envs, seed=seed)
    batch, _ = sim.reset()
    yield batch
    per_task = switch_every // num_envs
    for task_index in range(switches + 1):
        for k in range(per_task):
            last = k == per_task - 1 and task_index < switches
            switch_to = PRESETS[TASKS[(task_index + 1) % len(TASKS)]] if last else None
            batch, _ = sim.step(actor(batch), switch_to=switch_to)
            yield batch


def _upside_down(sim: CheetahBatch, i: int) -> None:
    qpos = sim.data(i).qpos.copy()
    qpos[1], qpos[2] = -0.6, math.pi   # low, half a turn about the pitch axis: on its back
    sim.set_state(i, qpos, np.zeros(sim.model.nv))


def _upright(sim: CheetahBatch, i: int) -> None:
    qpos = sim.model.qpos0.copy()
    qpos[0] = sim.data(i).qpos[0]      # where it lay, standing in the initial pose
    sim.set_state(i, qpos, np.zeros(sim.model.nv))


@dataclass
class TrueFlip:
    env: int
    start: int        # step id of its first step upside down
    end: int          # step id of its last
    recovered: bool   # it ended with the torso coming up (not with the episode or the stream)


class FlipStream:
    """Gentle random actions on vanilla (no cheetah flips by itself) with flips by script.

    At seeded random times an env is turned onto its back and, a random number of steps
    later, set upright again; it then stays upright at least `FLIP_REST` steps, so that one
    scripted flip is not mistaken for the next. `flips` are the scripted flips that lasted at least
    `TRUTH_MIN_STEPS` steps (the ground truth), `blips` the shorter ones (too brief to call
    either way: an event on one is not judged).
    """

    def __init__(self, seed: int, num_envs: int, steps: int) -> None:
        self.seed, self.num_envs, self.steps = seed, num_envs, steps
        self.flips: list[TrueFlip] = []
        self.blips: list[TrueFlip] = []

    def batches(self) -> Iterator[StepBatch]:
        rng = np.random.default_rng(self.seed)
        act = random_actor(self.seed + 1)
        sim = CheetahBatch(PRESETS[TASKS[0]], num_envs=self.num_envs, seed=self.seed)
        batch, _ = sim.reset()
        yield batch
        start = np.full(self.num_envs, -1)      # step id of a scripted flip's first batch (-1: none)
        right_at = np.zeros(self.num_envs, dtype=np.int64)
        rest_until = np.zeros(self.num_envs, dtype=np.int64)
        for t in range(self.steps):
            next_id = batch.step_id + 1
            for i in range(self.num_envs):
                if start[i] < 0 and t >= rest_until[i] and rng.random() < 1.0 / FLIP_EVERY:
                    _upside_down(sim, i)
                    start[i], right_at[i] = next_id, t + rng.integers(FLIP_HOLD[0], FLIP_HOLD[1] + 1)
                elif start[i] >= 0 and right_at[i] == t:
                    _upright(sim, i)
                    self._record(TrueFlip(i, int(start[i]), next_id - 1, recovered=True))
                    start[i], rest_until[i] = -1, t + FLIP_REST
            batch, _ = sim.step(GENTLE_ACTIONS * act(batch))
            for i in np.flatnonzero(batch.done & (start >= 0)):   # the episode ended first
                self._record(TrueFlip(int(i), int(start[i]), batch.step_id, recovered=False))
                start[i] = -1
            yield batch
        for i in np.flatnonzero(start >= 0):
            self._record(TrueFlip(int(i), int(start[i]), batch.step_id, recovered=False))

    def _record(self, flip: TrueFlip) -> None:
        (self.flips if flip.end - flip.start + 1 >= TRUTH_MIN_STEPS else self.blips).append(flip)


# --- flip ground truth ----------------------------------------------------------------------

class FlipTruth:
    """True flips from the sim's pitch and contact flags (see the module's definition)."""

    def __init__(self) -> None:
        self.flips: list[TrueFlip] = []
        self._start: np.ndarray | None = None   # step id the current upside-down run began (-1: none)
        self._touched: np.ndarray | None = None
        self._last = -1

    def observe(self, batch: StepBatch) -> None:
        if batch.is_reset or self._start is None:
            self._close_all(recovered=False)
            self._start = np.full(batch.num_envs, -1)
            self._touched = np.zeros(batch.num_envs, dtype=bool)
            if batch.is_reset:
                return
        step = batch.step_id
        upside_down = np.abs(batch.pitch) > math.pi / 2
        for i in np.flatnonzero(~upside_down & (self._start >= 0)):
            self._close(int(i), step - 1, recovered=True)
        began = upside_down & (self._start < 0)
        self._start[began] = step
        self._touched |= upside_down & batch.flipped
        for i in np.flatnonzero(batch.done & (self._start >= 0)):
            self._close(int(i), step, recovered=False)
        self._last = step

    def finish(self) -> list[TrueFlip]:
        self._close_all(recovered=False)
        return self.flips

    def _close_all(self, recovered: bool) -> None:
        if self._start is not None:
            for i in np.flatnonzero(self._start >= 0):
                self._close(int(i), self._last, recovered)

    def _close(self, i: int, end: int, recovered: bool) -> None:
        if end - self._start[i] + 1 >= TRUTH_MIN_STEPS and self._touched[i]:
            self.flips.append(TrueFlip(i, int(self._start[i]), int(end), recovered))
        self._start[i], self._touched[i] = -1, False


# --- scoring --------------------------------------------------------------------------------

@dataclass
class ChangeScore:
    switches: int = 0
    delays: list[int] = field(default_factory=list)   # env-steps, one per detected switch
    false_alarms: int = 0
    env_steps: int = 0

    def add(self, other: ChangeScore) -> ChangeScore:
        return ChangeScore(self.switches + other.switches, self.delays + other.delays,
                           self.false_alarms + other.false_alarms, self.env_steps + other.env_steps)

    def summary(self) -> dict:
        return {
            "recall": len(self.delays) / self.switches if self.switches else None,
            "false_alarms_per_1m": 1e6 * self.false_alarms / self.env_steps if self.env_steps else None,
            "median_delay": statistics.median(self.delays) if self.delays else None,
            "max_delay": max(self.delays) if self.delays else None,
            "detected": len(self.delays),
            "switches": self.switches,
            "false_alarms": self.false_alarms,
        }


def score_changes(event_steps: list[int], switches: list[int], env_steps: int, max_delay: int) -> ChangeScore:
    """Match change events (env-steps) to true switches (env-steps); see dpa_detector.scoring."""
    delays, alarms = match_switches(event_steps, switches, max_delay)
    return ChangeScore(switches=len(switches), delays=[d for d in delays if d is not None],
                       false_alarms=len(alarms), env_steps=env_steps)


@dataclass
class FlipScore:
    events: int = 0
    matched_events: int = 0
    truths: int = 0
    found: int = 0
    delays: list[int] = field(default_factory=list)   # steps from the true flip's start to its event
    recovery_events: int = 0
    matched_recoveries: int = 0
    recovered_truths: int = 0

    def add(self, o: FlipScore) -> FlipScore:
        return FlipScore(self.events + o.events, self.matched_events + o.matched_events, self.truths + o.truths,
                         self.found + o.found, self.delays + o.delays, self.recovery_events + o.recovery_events,
                         self.matched_recoveries + o.matched_recoveries, self.recovered_truths + o.recovered_truths)

    def summary(self) -> dict:
        ratio = lambda a, b: a / b if b else None  # noqa: E731
        return {
            "precision": ratio(self.matched_events, self.events),
            "recall": ratio(self.found, self.truths),
            "median_delay_steps": statistics.median(self.delays) if self.delays else None,
            "recovery_precision": ratio(self.matched_recoveries, self.recovery_events),
            "recovery_recall": ratio(self.matched_recoveries, self.recovered_truths),
            "flip_events": self.events,
            "true_flips": self.truths,
            "recovery_events": self.recovery_events,
            "true_recoveries": self.recovered_truths,
        }


def _near(e: FlipEvent, t: TrueFlip, first: int, last: int) -> bool:
    return e.env == t.env and first <= e.step_id <= last


def score_flips(events: list[FlipEvent], truth: list[TrueFlip], recover_steps: int,
                ignore: list[TrueFlip] = ()) -> FlipScore:
    """Match flip and recovery events to true flips, env by env (step ids).

    A FLIP matches a true flip [start, end] of its env when start - TOLERANCE <= step <=
    end + TOLERANCE (the first such event only); a RECOVERY matches one that ended by
    coming up when end - TOLERANCE <= step <= end + recover_steps + TOLERANCE. Events that
    match nothing true but fall that near a flip in `ignore` (too brief to judge) are not
    counted at all.
    """
    flips = [e for e in events if e.kind == FLIP]
    recoveries = [e for e in events if e.kind == RECOVERY]
    used_flips: set[int] = set()
    used_recoveries: set[int] = set()
    score = FlipScore(truths=len(truth), recovered_truths=sum(t.recovered for t in truth))
    for t in truth:
        hits = [k for k, e in enumerate(flips)
                if k not in used_flips and _near(e, t, t.start - TOLERANCE, t.end + TOLERANCE)]
        if hits:
            first = min(hits, key=lambda k: flips[k].step_id)
            used_flips.add(first)
            score.found += 1
            score.delays.append(flips[first].step_id - t.start)
        if t.recovered:
            hits = [k for k, e in enumerate(recoveries) if k not in used_recoveries
                    and _near(e, t, t.end - TOLERANCE, t.end + recover_steps + TOLERANCE)]
            if hits:
                used_recoveries.add(min(hits, key=lambda k: recoveries[k].step_id))
    unjudged_flips = {k for k, e in enumerate(flips) if k not in used_flips
                      and any(_near(e, t, t.start - TOLERANCE, t.end + TOLERANCE) for t in ignore)}
    unjudged_recoveries = {k for k, e in enumerate(recoveries) if k not in used_recoveries
                           and any(_near(e, t, t.end - TOLERANCE, t.end + recover_steps + TOLERANCE) for t in ignore)}
    score.events = len(flips) - len(unjudged_flips)
    score.recovery_events = len(recoveries) - len(unjudged_recoveries)
    score.matched_events = len(used_flips)
    score.matched_recoveries = len(used_recoveries)
    return score


# --- one pass over a stream -----------------------------------------------------------------

@dataclass
class StreamResult:
    name: str
    env_steps: int
    switches: list[int]
    changes: dict[str, list[int]]          # method -> env-steps of its events
    labels: dict[str, set[str]]            # method -> task labels it reported
    busy_s: dict[str, float]               # method -> time spent in observe()
    batches: int
    flip_events: list[FlipEvent]
    natural_flips: list[TrueFlip]          # true flips by the sim's pitch and contact flags


def run_stream(name: str, batches: Iterator[StepBatch], switches: list[int],
               detectors: dict[str, ChangeDetector], flip_config: FlipDetectorConfig) -> StreamResult:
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


# --- report ---------------------------------------------------------------------------------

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
    columns = ("recall", "detected", "switches", "false_alarms", "false_alarms_per_1m", "median_delay",
               "max_delay", "labels", "ms_per_batch")
    header = ("stream", "method") + columns
    rows = [(stream, method, *(_fmt(r[c]) for c in columns))
            for stream, per_method in [*result["streams"].items(), ("all", result["methods"])]
            for method, r in per_method.items()]
    widths = [max(len(h), *(len(r[k]) for r in rows)) if rows else len(h) for k, h in enumerate(header)]
    print("task changes (delays in env-steps; a switch is detected by the first event within "
          f"{result['max_delay']:,} env-steps, before the next switch)", file=out)
    for r in [header, *rows]:
        print("  ".join(c.rjust(w) if k > 1 else c.ljust(w) for k, (c, w) in enumerate(zip(r, widths))), file=out)
    for title, key in (("scripted flips (flip stream)", "flip"), ("natural flips (switch streams)", "flip_natural")):
        f = result[key]
        print(f"{title}: {f['flip_events']} flip events for {f['true_flips']} true flips: precision "
              f"{_fmt(f['precision'])}, recall {_fmt(f['recall'])}, median delay {_fmt(f['median_delay_steps'])} "
              f"steps; {f['recovery_events']} recovery events for {f['true_recoveries']} true recoveries: "
              f"precision {_fmt(f['recovery_precision'])}, recall {_fmt(f['recovery_recall'])}", file=out)


def evaluate(args: argparse.Namespace, policy: tuple[Actor, str] | None, note: Callable[[str], None]) -> dict:
    """Run every stream, score every detector; `policy` (an actor and its anchor id) adds that stream."""
    t_start = time.monotonic()
    makers = detector_factories(args.methods, args.detector_config)
    switches = [args.switch_every * (j + 1) for j in range(args.switches)]
    streams: list[tuple[str, Callable[[], Iterator[StepBatch]]]] = [
        ("random", lambda: switch_stream(random_actor(args.seed), args.seed, args.num_envs, args.switch_every,
                                         args.switches))]
    anchor_id = None
    if policy is not None:
        actor, anchor_id = policy
        streams.append(("policy", lambda: switch_stream(actor, args.seed + 1, args.num_envs, args.switch_every,
                                                        args.switches)))
    if args.learning:
        store = Path(tempfile.mkdtemp(prefix="dpa-detect-eval-anchors-"))
        total = args.switch_every * (args.switches + 1)
        learner = fresh_learner(args.seed + 3, args.num_envs, total, store)
        streams.append(("learning", lambda: switch_stream(learner.on_batch, args.seed + 3, args.num_envs,
                                                          args.switch_every, args.switches)))
    flip_config = args.detector_config.flip
    results = []
    for name, make_stream in streams:
        detectors = {m: make() for m, make in makers.items()}
        results.append(run_stream(name, make_stream(), switches, detectors, flip_config))
        note(f"detect-eval: {name} stream done ({results[-1].env_steps:,} env-steps, "
             f"{time.monotonic() - t_start:.0f} s)")

    per_stream, pooled = {}, {}
    for method in makers:
        total, busy, batches, labels = ChangeScore(), 0.0, 0, 0
        for r in results:
            s = score_changes(r.changes[method], r.switches, r.env_steps, args.max_delay)
            row = method_row(s, r.busy_s[method], r.batches, len(r.labels[method]))
            per_stream.setdefault(r.name, {})[method] = row
            total, busy, batches = total.add(s), busy + r.busy_s[method], batches + r.batches
            labels = max(labels, len(r.labels[method]))
        pooled[method] = method_row(total, busy, batches, labels)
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
        "anchor": anchor_id,
        "streams": per_stream,
        "flip_natural": natural.summary(),
        "flip_stream_env_steps": flip_env_steps,
        "wall_s": round(time.monotonic() - t_start, 1),
    }


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="dpa detect-eval", description=__doc__.splitlines()[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--seed", type=int, default=0, help="seeds the sims, the actions and the scripted flips")
    p.add_argument("--switch-every", type=int, default=100_000, help="env-steps between task switches")
    p.add_argument("--switches", type=int, default=5, help="task switches per stream (vanilla <-> bigleg)")
    p.add_argument("--num-envs", type=int, default=16, help="cheetahs stepped together")
    p.add_argument("--max-delay", type=int, default=50_000,
                   help="env-steps after a switch within which an event detects it (and before the next switch)")
    p.add_argument("--anchors", default=None, help="anchor store folder: adds a stream acted by its best anchor")
    p.add_argument("--learning", action="store_true",
                   help="adds a stream acted by a PPO learner training from scratch on it (slow: ~10 min "
                        "at the defaults)")
    p.add_argument("--methods", default=",".join(METHODS), help=f"comma-separated, any of {','.join(METHODS)}")
    p.add_argument("--config", default=None, help="detector parameters: the dpa_detector section of this file "
                                                  "(e.g. config/detector.yaml; default: the built-in defaults)")
    p.add_argument("--flip-steps", type=int, default=2000, help="batches of the flip stream (0: none)")
    p.add_argument("--torch-threads", type=int, default=1, help="torch threads (policy, dynamics detector)")
    p.add_argument("--quiet", action="store_true", help="print only the JSON line")
    return p


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    args.methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    unknown = [m for m in args.methods if m not in METHODS]
    if unknown:
        parser.error(f"unknown methods {unknown}; known: {list(METHODS)}")
    if args.num_envs < 1 or args.switches < 0 or args.switch_every < args.num_envs or args.max_delay < 1:
        parser.error("need --num-envs >= 1, --switches >= 0, --switch-every >= --num-envs and --max-delay >= 1")
    if args.switch_every % args.num_envs:
        parser.error(f"--switch-every ({args.switch_every}) must be a multiple of --num-envs ({args.num_envs})")
    try:
        args.detector_config = load_detector_config(args.config)
    except (ConfigError, ValueError) as err:
        parser.error(str(err))
    if args.anchors is not None and not (Path(args.anchors) / "index.json").is_file():
        parser.error(f"--anchors {args.anchors}: not an anchor store (no index.json)")

    def note(text: str) -> None:  # progress, on stderr: stdout keeps the table and the JSON line
        if not args.quiet:
            print(text, file=sys.stderr, flush=True)

    import torch  # the policy and the dynamics detector use it; one thread each keeps runs comparable

    torch.set_num_threads(args.torch_threads)
    policy = None
    if args.anchors is not None:
        from dpa_learner.anchor_store import AnchorStoreError

        try:
            policy = policy_actor(Path(args.anchors), args.seed)
        except (ValueError, AnchorStoreError) as err:  # no anchors, or its weight file is unusable
            print(f"dpa detect-eval: {err}", file=sys.stderr)
            return 2
    result = evaluate(args, policy, note)
    if not args.quiet:
        print_table(result)
    print(json.dumps(result), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
