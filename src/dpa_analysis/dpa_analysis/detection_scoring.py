"""Scoring change events against the true switch points (the scoreboard and the analysis).

Switch k at env-step s_k is detected by the first event e with s_k < e <= w_k, where w_k is
the next switch s_{k+1} (an event exactly there was fired by the last batch stepped on the
old body), or s_k + max_delay when that comes first. Its delay is e - s_k. Every event that
detects no switch is a false alarm.
"""

from __future__ import annotations

import math
from collections.abc import Sequence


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
