"""What the sim node does, without ROS: lockstep bookkeeping, task switches, idle stepping.

The node turns messages into calls on a SimSession and publishes what comes back, so all
the behaviour (and every check on bad input) is testable without a ROS graph.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from dpa_msgs_py.records import ActionBatch, EpisodeSummary, MalformedRecord, StepBatch, record_state
from dpa_sim.config import SimConfig
from dpa_sim.morphology import resolve_morphologies
from dpa_sim.robot_batch import RobotBatch


class StaleAction(ValueError):
    """An action batch answers a step the sim has already left (e.g. after a task switch)."""


@dataclass
class SimOutput:
    """What to publish after one call: the new batch and the episodes that ended."""

    batch: StepBatch
    episodes: list[EpisodeSummary]
    task_changed: bool = False


@dataclass
class SimCounters:
    rejected_actions: int = 0  # malformed: wrong size, NaN/Inf, bad layout
    stale_actions: int = 0  # well-formed but answering an old step id
    last_rejection: str = ""
    task_switches: int = 0
    episodes: int = 0


class SimSession:
    def __init__(self, config: SimConfig) -> None:
        config.validate()
        self.config = config
        self.morphologies = resolve_morphologies(config.tasks, config.morphology_file, config.robot)
        self.core = RobotBatch(
            self.morphologies[config.initial_task],
            num_envs=config.num_envs,
            seed=config.seed,
            flip=config.flip,
            max_episode_steps=config.max_episode_steps,
            physics_threads=config.physics_threads,
        )
        self.counters = SimCounters()
        self._idle_rng = np.random.default_rng(config.seed)
        # The schedule says where every block starts; the sim keeps only which block it is in.
        self.schedule = config.schedule()
        self.block = 0
        self.current = self._record(*self.core.reset())

    @property
    def task(self) -> str:
        return self.core.morphology.name

    @property
    def env_steps(self) -> int:
        return self.core.env_steps

    @property
    def next_switch(self) -> int | None:
        """The env-step where the current block ends (None: no schedule)."""
        return self.schedule.next_switch(self.block)

    def _record(
        self, batch: StepBatch, episodes: list[EpisodeSummary], task_changed: bool = False
    ) -> SimOutput:
        self.current = SimOutput(batch, episodes, task_changed)
        self.counters.episodes += len(episodes)
        self.counters.task_switches += int(task_changed)
        return self.current

    # --- stepping -------------------------------------------------------------------------

    def step(self, actions: np.ndarray, during: Callable[[], None] | None = None) -> SimOutput:
        """Step all envs once, then switch task if the batch reached the end of its block
        (all envs reset on the next block's task); `during`: see RobotBatch.step."""
        switch_to = None
        after = self.env_steps + self.config.num_envs
        if self.next_switch is not None and after >= self.next_switch:
            self.block = self.schedule.block_at(after)
            task = self.schedule.task_of(self.block)
            # a set_task call may have gone there already: nothing to switch then
            switch_to = self.morphologies[task] if task != self.task else None
        batch, episodes = self.core.step(actions, switch_to=switch_to, during=during)
        return self._record(batch, episodes, task_changed=switch_to is not None)

    def act(self, action: ActionBatch) -> SimOutput:
        """Apply the learner's answer to the current batch. Raises MalformedRecord or StaleAction."""
        try:
            action.validate(self.config.num_envs, self.core.act_dim)
        except MalformedRecord as err:
            self.reject(str(err))
            raise
        if action.step_id != self.current.batch.step_id:
            self.counters.stale_actions += 1
            raise StaleAction(
                f"action answers step {action.step_id}, sim is at step {self.current.batch.step_id}"
            )
        return self.step(action.actions)

    def reject(self, reason: str) -> None:
        self.counters.rejected_actions += 1
        self.counters.last_rejection = reason

    def idle_actions(self) -> np.ndarray:
        shape = (self.config.num_envs, self.core.act_dim)
        if self.config.idle_action == "random":
            return self._idle_rng.uniform(-1.0, 1.0, size=shape)
        return np.zeros(shape)

    # --- state ----------------------------------------------------------------------------

    def state_dict(self) -> dict:
        """The session as plain data and NumPy arrays: the sim core, its block of the schedule,
        the counters and the batch waiting for its actions (`load_state_dict` goes on from it)."""
        return {
            "core": self.core.state_dict(),
            "block": self.block,
            "idle_rng": self._idle_rng.bit_generator.state,
            "counters": dataclasses.asdict(self.counters),
            "current": record_state(self.current.batch),
        }

    def load_state_dict(self, state: dict) -> None:
        """Go on from `state_dict()`. ValueError (nothing changed) when it is of another sim."""
        body = state["core"]["morphology"]
        if body not in self.morphologies:
            raise ValueError(f"sim state is on task {body!r}; this sim has {self.config.tasks}")
        batch = StepBatch(**state["current"])
        if batch.num_envs != self.config.num_envs:
            raise ValueError(f"sim state has {batch.num_envs} envs, this sim {self.config.num_envs}")
        self.core.load_state_dict(state["core"], self.morphologies[body])
        self.block = self._block_of(state)
        self._idle_rng.bit_generator.state = state["idle_rng"]
        self.counters = SimCounters(**state["counters"])
        self.current = SimOutput(batch, [])

    # --- the sim's place in a run (for a sim node that restarts) -----------------------------

    def progress(self) -> dict:
        """Where the run is: env-steps, step id, task, block of the schedule and where it ends.
        A sim started again from it (`resume_progress`) keeps the task blocks on their
        schedule; only the episodes under way are lost (its envs start afresh)."""
        return {
            "env_steps": self.env_steps,
            "step_id": self.current.batch.step_id,
            "task": self.task,
            "block": self.block,
            "next_switch": self.next_switch,
        }

    def resume_progress(self, progress: dict) -> SimOutput:
        """Go on from `progress()`: its task and counters, every env reset (a reset batch,
        which a learner takes as every episode cut). ValueError for a task it does not have."""
        task = progress["task"]
        if task not in self.morphologies:
            raise ValueError(f"progress is on task {task!r}; this sim has {self.config.tasks}")
        if task != self.task:
            self.core.set_morphology(self.morphologies[task])
        self.core.env_steps, self.core.step_id = int(progress["env_steps"]), int(progress["step_id"])
        self.block = self._block_of(progress)
        batch, cut = self.core.reset()
        return self._record(batch, cut, task_changed=True)

    def _block_of(self, saved: dict) -> int:
        """The block a saved state or progress is in; one saved before blocks were kept is in
        the block that holds its env-steps."""
        block = saved.get("block")
        return int(block) if block is not None else self.schedule.block_at(self.env_steps)

    # --- services -------------------------------------------------------------------------

    def set_task(self, task: str) -> tuple[SimOutput | None, str]:
        """Swap to `task` (all envs reset). Returns (output or None if nothing changed, summary).
        A schedule goes on as it was: its next switch is to its next block's task."""
        if task not in self.morphologies:
            raise ValueError(f"unknown task {task!r}; configured: {self.config.tasks}")
        if task == self.task:
            return None, f"already on {task}; nothing changed"
        old = self.task
        batch, cut = self.core.set_morphology(self.morphologies[task])
        out = self._record(batch, cut, task_changed=True)
        return out, (
            f"switched {old} -> {task} at env-step {self.env_steps}: "
            f"{len(cut)} episodes cut, {self.config.num_envs} envs reset"
        )

    def reset(self) -> tuple[SimOutput, str]:
        batch, cut = self.core.reset()
        out = self._record(batch, cut)
        return (
            out,
            f"reset {self.config.num_envs} envs on {self.task} at env-step {self.env_steps}: "
            f"{len(cut)} episodes cut",
        )
