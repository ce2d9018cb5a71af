"""What the command line (or a sweep's setting) changes in an experiment file.

Its own module, free of the configs it changes, so that `dpa --help` builds the flags of
`dpa train` and `dpa sweep` from it without importing the packages; `run_plan.override`
applies it.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from dpa_msgs_py.params import option


@dataclass
class RunOverrides:
    """What the command line or a sweep's setting changes in an experiment file (None: keep it)."""

    seed: int | None = option(None, "the sim's and PPO's seed, whatever a setting says")
    total_steps: int | None = option(None, "the run's env-steps (dpa_learner.total_env_steps)")
    switch_every: int | None = option(
        None, "env-steps between task switches (0: never); it replaces the file's blocks too"
    )
    task: str | None = option(
        None, "the task to start on (with switch_every 0: a single-task reference run for forward transfer)"
    )
    anchor_lambda: float | None = option(None, "the anchor penalty's weight (dpa_learner.anchor.lam)")
    anchor_tau: float | None = option(None, "the good-policy threshold of every task")
    setting: dict = field(default_factory=dict)  # node name -> parameters it sets (nested)

    FLAGS = ("seed", "total_steps", "switch_every", "task", "anchor_lambda", "anchor_tau")
