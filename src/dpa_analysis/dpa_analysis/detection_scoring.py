"""Scoring change events against the true switch points (the scoreboard, the analysis and the
results report).

Switch k at env-step s_k is detected by the first event e with s_k < e <= w_k, where w_k is
the next switch s_{k+1} (an event exactly there was fired by the last batch stepped on the
old body), or s_k + max_delay when that comes first. Its delay is e - s_k. Every event that
detects no switch is a false alarm. A learner that follows a detector also needs the right
label: a return to a known body must get that body's label back, a new body a new one
(`score_labels`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

from dpa_msgs_py.records import TaskChange


def match_switches(
    event_steps: Sequence[int], switches: Sequence[int], max_delay: float = math.inf
) -> tuple[list[int | None], list[int]]:
    """Per switch (in order) its delay or None when missed; and the false alarms' env-steps."""
    events = sorted(event_steps)
    switches = sorted(switches)
    delays: list[int | None] = []
    matched: set[int] = set()
    for k, s in enumerate(switches):
        until = min(s + max_delay, switches[k + 1] if k + 1 < len(switches) else math.inf)
        first = next((i for i, e in enumerate(events) if s < e <= until), None)
        delays.append(None if first is None else events[first] - s)
        if first is not None:
            matched.add(first)
    return delays, [e for i, e in enumerate(events) if i not in matched]


@dataclass
class LabelScore:
    """How the task labels a detector gave a run match the bodies the sim really ran."""

    switches: int
    delays: list[int]  # env-steps from each detected switch to its detection
    false_alarms: int  # changes reported where no switch was
    returns: int  # switches back to a body the run had trained before
    returns_relabelled: int  # of them: detected, with the label that body got first
    new_bodies: int  # switches to a body not seen before
    new_bodies_new_label: int  # of them: detected, with a label not used before


def score_labels(
    changes: Sequence[TaskChange], blocks: Sequence[tuple[str, int]], first_label: str
) -> LabelScore:
    """`changes` (in any order) against the schedule's blocks ((body, start env-step), in
    order); the detector called the first body `first_label`. A body's label is the one its
    first block was detected with (block 0: `first_label`)."""
    events = sorted(changes, key=lambda c: c.env_steps)
    delays, false_alarms = match_switches([c.env_steps for c in events], [start for _, start in blocks[1:]])
    label_of = {blocks[0][0]: first_label}
    score = LabelScore(len(blocks) - 1, [d for d in delays if d is not None], len(false_alarms), 0, 0, 0, 0)
    for (body, start), delay in zip(blocks[1:], delays):
        detected = None
        if delay is not None:
            k = next(i for i, c in enumerate(events) if c.env_steps == start + delay)
            detected, used = events[k].to_task, {first_label, *(c.to_task for c in events[:k])}
        if body in label_of:
            score.returns += 1
            score.returns_relabelled += detected is not None and detected == label_of[body]
        else:
            score.new_bodies += 1
            score.new_bodies_new_label += detected is not None and detected not in used
            label_of[body] = detected
    return score
