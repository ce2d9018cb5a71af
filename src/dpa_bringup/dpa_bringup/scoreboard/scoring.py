"""Scoring the scoreboard's events: change events against switches, flip events against true flips."""

from __future__ import annotations

import statistics
from dataclasses import dataclass, field

from dpa_analysis.detection_scoring import match_switches
from dpa_bringup.scoreboard.ground_truth import TrueFlip
from dpa_msgs_py.records import FLIP, RECOVERY, FlipEvent

TOLERANCE = 20  # steps of slack when matching flip events to true flips


@dataclass
class ChangeScore:
    switches: int = 0
    delays: list[int] = field(default_factory=list)  # env-steps, one per detected switch
    false_alarms: int = 0
    env_steps: int = 0

    def add(self, other: ChangeScore) -> ChangeScore:
        return ChangeScore(
            self.switches + other.switches,
            self.delays + other.delays,
            self.false_alarms + other.false_alarms,
            self.env_steps + other.env_steps,
        )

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
    """Match change events (env-steps) to true switches (env-steps); see dpa_analysis.detection_scoring."""
    delays, alarms = match_switches(event_steps, switches, max_delay)
    return ChangeScore(
        switches=len(switches),
        delays=[d for d in delays if d is not None],
        false_alarms=len(alarms),
        env_steps=env_steps,
    )


@dataclass
class FlipScore:
    events: int = 0
    matched_events: int = 0
    truths: int = 0
    found: int = 0
    delays: list[int] = field(default_factory=list)  # steps from the true flip's start to its event
    recovery_events: int = 0
    matched_recoveries: int = 0
    recovered_truths: int = 0

    def add(self, o: FlipScore) -> FlipScore:
        return FlipScore(
            self.events + o.events,
            self.matched_events + o.matched_events,
            self.truths + o.truths,
            self.found + o.found,
            self.delays + o.delays,
            self.recovery_events + o.recovery_events,
            self.matched_recoveries + o.matched_recoveries,
            self.recovered_truths + o.recovered_truths,
        )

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


def score_flips(
    events: list[FlipEvent], truth: list[TrueFlip], recover_steps: int, ignore: list[TrueFlip] = ()
) -> FlipScore:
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
        hits = [
            k
            for k, e in enumerate(flips)
            if k not in used_flips and _near(e, t, t.start - TOLERANCE, t.end + TOLERANCE)
        ]
        if hits:
            first = min(hits, key=lambda k: flips[k].step_id)
            used_flips.add(first)
            score.found += 1
            score.delays.append(flips[first].step_id - t.start)
        if t.recovered:
            hits = [
                k
                for k, e in enumerate(recoveries)
                if k not in used_recoveries
                and _near(e, t, t.end - TOLERANCE, t.end + recover_steps + TOLERANCE)
            ]
            if hits:
                used_recoveries.add(min(hits, key=lambda k: recoveries[k].step_id))
    unjudged_flips = {
        k
        for k, e in enumerate(flips)
        if k not in used_flips and any(_near(e, t, t.start - TOLERANCE, t.end + TOLERANCE) for t in ignore)
    }
    unjudged_recoveries = {
        k
        for k, e in enumerate(recoveries)
        if k not in used_recoveries
        and any(_near(e, t, t.end - TOLERANCE, t.end + recover_steps + TOLERANCE) for t in ignore)
    }
    score.events = len(flips) - len(unjudged_flips)
    score.recovery_events = len(recoveries) - len(unjudged_recoveries)
    score.matched_events = len(used_flips)
    score.matched_recoveries = len(used_recoveries)
    return score
