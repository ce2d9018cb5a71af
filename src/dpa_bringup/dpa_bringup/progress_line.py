"""The one-line progress of a training run on stderr, rewritten in place after each update."""

from __future__ import annotations

import sys

from dpa_msgs_py.records import UpdateStats


def print_progress(stats: UpdateStats, total_steps: int) -> None:
    bar = "#" * int(30 * stats.env_steps / total_steps)

    def fmt(value: float | None, spec: str) -> str:
        return "n/a" if value is None else format(value, spec)

    print(
        f"\r[{bar:<30}] {stats.env_steps:>9}/{total_steps} {stats.task:>8} "
        f"return {fmt(stats.episode_return_mean, '8.1f')} lambda {stats.anchor_lambda:.2f} "
        f"kl {fmt(stats.kl_anchor, '.4f')} {stats.env_steps_per_s:7.0f} steps/s",
        end="",
        file=sys.stderr,
        flush=True,
    )
