"""The sim's task schedule: which task trains at env-step t, and where each block starts.

A schedule is one cycle of blocks, each a task and its length in env-steps, run in order and
then again from the first, for as long as the run goes. The sim's parameters give it in one of
two ways (never both):

* `switch_every` K > 0: every task of `tasks` in turn, from `initial_task`, K env-steps each
  (vanilla -> bigleg -> bigfoot -> vanilla -> ... for three tasks);
* `blocks`: a list of "TASK:ENV_STEPS" items (a ROS parameter is a flat list of strings), e.g.
  ["vanilla:1000000", "bigleg:500000", "bigfoot:1000000"]. The sim starts on the first block,
  so `initial_task` must name its task.

With neither (switch_every 0, no blocks) there is no schedule: the run is one block of
`initial_task`, and the task changes only when the sim's set_task service is called.

The blocks of a run are counted from 0 over every cycle: block k starts at `block_start(k)`
and holds the env-steps up to the next start. The sim, the analysis of runs and the sweep's
single-task reference runs all take their blocks from here.
"""

from __future__ import annotations

import bisect
from collections.abc import Sequence
from dataclasses import dataclass
from itertools import accumulate


@dataclass(frozen=True)
class Block:
    task: str
    length: int  # env-steps


@dataclass(frozen=True)
class TaskSchedule:
    initial_task: str
    cycle: tuple[Block, ...] = ()  # empty: no schedule, the task changes only when asked
    explicit: bool = False  # whether the cycle was given as `blocks` (not by switch_every)

    @classmethod
    def of(
        cls, tasks: Sequence[str], initial_task: str, switch_every: int = 0, blocks: Sequence[str] = ()
    ) -> TaskSchedule:
        """The schedule the sim's parameters describe. ValueError, naming what is wrong, for bad
        blocks, both ways given at once, or an initial task that is not where the blocks start."""
        if initial_task not in tasks:
            raise ValueError(f"initial_task {initial_task!r} is not one of tasks {list(tasks)}")
        if switch_every < 0:
            raise ValueError(f"switch_every must be >= 0, got {switch_every}")
        if not blocks:
            first = tasks.index(initial_task)
            in_turn = [tasks[(first + k) % len(tasks)] for k in range(len(tasks))]
            return cls(initial_task, tuple(Block(t, switch_every) for t in in_turn) if switch_every else ())
        if switch_every:
            raise ValueError(
                f"give switch_every or blocks, not both (switch_every {switch_every}, blocks {list(blocks)})"
            )
        cycle = parse_blocks(blocks, tasks)
        if initial_task != cycle[0].task:
            raise ValueError(
                f"initial_task {initial_task!r} is not the first block's task {cycle[0].task!r}: "
                "the sim starts on the first block"
            )
        return cls(initial_task, cycle, explicit=True)

    @property
    def switches(self) -> bool:
        return bool(self.cycle)

    @property
    def _starts(self) -> list[int]:
        """Where each block of the cycle starts, from the cycle's start."""
        return [0, *accumulate(b.length for b in self.cycle)][:-1]

    @property
    def period(self) -> int:
        """The env-steps of one whole cycle."""
        return sum(b.length for b in self.cycle)

    def block_start(self, k: int) -> int:
        """The env-step block k of the run starts at (0 for block 0)."""
        if not self.cycle:
            if k:
                raise ValueError(f"no schedule: a run has one block, not block {k}")
            return 0
        cycles, i = divmod(k, len(self.cycle))
        return cycles * self.period + self._starts[i]

    def block_at(self, env_steps: int) -> int:
        """The block of the run that holds env-step `env_steps` (a block's start is its own)."""
        if not self.cycle:
            return 0
        cycles, into = divmod(env_steps, self.period)
        return cycles * len(self.cycle) + bisect.bisect_right(self._starts, into) - 1

    def task_of(self, k: int) -> str:
        """The task block k of the run trains."""
        return self.cycle[k % len(self.cycle)].task if self.cycle else self.initial_task

    def next_switch(self, k: int) -> int | None:
        """The env-step where block k ends and the next begins (None: no schedule)."""
        return self.block_start(k + 1) if self.cycle else None

    def blocks_until(self, total_env_steps: int) -> list[tuple[str, int]]:
        """(task, start env-step) of every block that starts in a run of `total_env_steps`."""
        out, k = [(self.task_of(0), 0)], 1
        while self.cycle and (start := self.block_start(k)) < total_env_steps:
            out.append((self.task_of(k), start))
            k += 1
        return out

    def first_length(self, task: str) -> int | None:
        """The length of `task`'s first block (None: no block trains it)."""
        return next((b.length for b in self.cycle if b.task == task), None)


def parse_blocks(items: Sequence[str], tasks: Sequence[str]) -> tuple[Block, ...]:
    """The blocks of "TASK:ENV_STEPS" items. ValueError naming the first bad item: malformed, a
    task not in `tasks`, a length that is not > 0, or a task that follows itself (each block
    boundary is a switch; the cycle's last block is followed by its first)."""
    cycle = []
    for item in items:
        task, sep, length = item.rpartition(":")
        task = task.strip()
        try:
            steps = int(length)
        except ValueError:
            steps = None
        if not sep or not task or steps is None:
            raise ValueError(f"blocks item {item!r} is not TASK:ENV_STEPS (e.g. 'bigleg:1000000')")
        if task not in tasks:
            raise ValueError(f"blocks item {item!r}: unknown task {task!r}; tasks are {list(tasks)}")
        if steps <= 0:
            raise ValueError(f"blocks item {item!r}: its length must be > 0 env-steps")
        if cycle and cycle[-1].task == task:
            raise ValueError(f"blocks item {item!r} follows a block of the same task: make them one block")
        cycle.append(Block(task, steps))
    if len(cycle) < 2:
        raise ValueError(f"blocks {list(items)}: fewer than two blocks never switch; for one task give none")
    if cycle[-1].task == cycle[0].task:
        raise ValueError(
            f"blocks item {items[-1]!r}: the last block's task is the first's, which follows it "
            "when the cycle starts again: make them one block"
        )
    return tuple(cycle)
