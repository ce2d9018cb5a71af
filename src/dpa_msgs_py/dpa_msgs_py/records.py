"""The typed records that travel between DPA nodes (plain Python and NumPy, no ROS).

A record is what the code works with; `batch_codec` and `event_codec` turn records into
standard ROS messages and back.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

# The parts of the sim's per-step reward. The unshaped ones sum to the robot's Gymnasium v5
# reward (`healthy` is zero for HalfCheetah, `contact` for all but Ant); the head
# parts are the optional flip counter-measures (zero when they are switched off).
REWARD_PARTS = ("run", "ctrl", "head_contact", "head_height", "healthy", "contact")
UNSHAPED_REWARD_PARTS = ("run", "ctrl", "healthy", "contact")


class MalformedRecord(ValueError):
    """A record (or the message it came from) has the wrong shape or non-finite values."""


def _require_finite(name: str, values: np.ndarray) -> None:
    if not np.all(np.isfinite(values)):
        rows = sorted(set(np.argwhere(~np.isfinite(values))[:, 0].tolist()))
        raise MalformedRecord(f"{name} has NaN or Inf values (env rows {rows[:8]})")


def _require_shape(name: str, values: np.ndarray, shape: tuple[int, ...]) -> None:
    if values.shape != shape:
        raise MalformedRecord(f"{name} has shape {values.shape}, expected {shape}")


@dataclass(frozen=True)
class BatchShape:
    """What a learner must be built for: the number of envs and the widths of obs and action."""

    num_envs: int
    obs_dim: int
    act_dim: int


@dataclass
class StepBatch:
    """What the sim reports after stepping all N envs once (or after resetting them).

    Envs reset themselves when an episode ends (Gymnasium's same-step autoreset): `obs` is
    then the first observation of the new episode and `final_obs` the last of the old one.
    """

    step_id: int  # increases by one with every batch the sim publishes
    obs: np.ndarray  # (N, obs_dim) observation to act on
    final_obs: np.ndarray  # (N, obs_dim) observation the transition ended in
    action: np.ndarray  # (N, act_dim) the action that made the transition (0 in a reset)
    reward: np.ndarray  # (N,) reward of the transition: the sum of reward_parts
    reward_parts: np.ndarray  # (N, len(REWARD_PARTS))
    terminated: np.ndarray  # (N,) bool
    truncated: np.ndarray  # (N,) bool: time limit, task switch or reset
    flipped: np.ndarray  # (N,) bool: the robot fell or flipped (dpa_sim.robots says how it is told)
    pitch: np.ndarray  # (N,) the torso's angle from upright (rad): a pitch, Ant's tilt
    # True when no transition happened: every env starts a fresh episode at `obs`.
    is_reset: bool = False
    task: str = ""  # the task `obs` belong to (the next action acts there)
    env_steps: int = 0  # the sim's env-step count after this batch (N per stepped batch)
    obs_names: tuple[str, ...] = field(default_factory=tuple)
    action_names: tuple[str, ...] = field(default_factory=tuple)

    @property
    def num_envs(self) -> int:
        return int(self.obs.shape[0])

    @property
    def shape(self) -> BatchShape:
        return BatchShape(self.num_envs, int(self.obs.shape[1]), int(self.action.shape[1]))

    @property
    def done(self) -> np.ndarray:
        return self.terminated | self.truncated

    @property
    def unshaped_reward(self) -> np.ndarray:
        idx = [REWARD_PARTS.index(p) for p in UNSHAPED_REWARD_PARTS]
        return self.reward_parts[:, idx].sum(axis=1)

    def validate(self) -> None:
        n, d = self.obs.shape
        _require_shape("final_obs", self.final_obs, (n, d))
        for name in ("reward", "terminated", "truncated", "flipped", "pitch"):
            _require_shape(name, getattr(self, name), (n,))
        _require_shape("reward_parts", self.reward_parts, (n, len(REWARD_PARTS)))
        if self.action.ndim != 2 or self.action.shape[0] != n:
            raise MalformedRecord(f"action has shape {self.action.shape}, expected ({n}, act_dim)")
        for name in ("obs", "final_obs", "action", "reward", "reward_parts", "pitch"):
            _require_finite(name, getattr(self, name))
        if self.obs_names and len(self.obs_names) != d:
            raise MalformedRecord(f"{len(self.obs_names)} obs names for {d} obs columns")
        if self.action_names and len(self.action_names) != self.action.shape[1]:
            raise MalformedRecord(
                f"{len(self.action_names)} action names for {self.action.shape[1]} action columns"
            )


@dataclass
class ActionBatch:
    """The learner's answer to StepBatch `step_id`: one action row per env."""

    step_id: int
    actions: np.ndarray  # (N, act_dim)
    action_names: tuple[str, ...] = field(default_factory=tuple)

    def validate(self, num_envs: int, act_dim: int) -> None:
        _require_shape("actions", self.actions, (num_envs, act_dim))
        _require_finite("actions", self.actions)


@dataclass
class EpisodeSummary:
    """One finished episode of one env, as the sim reports it on /dpa/episode."""

    env: int
    task: str
    episode_return: float  # sum of the (possibly shaped) reward the learner sees
    unshaped_return: float  # the robot's Gymnasium return: the unshaped parts only
    length: int
    flip_steps: int  # steps fallen or flipped
    terminated: bool  # ended by termination (flip), not by truncation
    env_steps: int  # sim-wide env-step count when the episode ended

    @property
    def flipped(self) -> bool:
        return self.flip_steps > 0


@dataclass
class Event:
    """A named event with a one-line summary and machine-readable values (one status)."""

    name: str  # e.g. the detector method, or "episode"
    message: str
    values: dict[str, str] = field(default_factory=dict)


def task_label(index: int) -> str:
    """Detectors name the tasks they find in order of appearance: task_0, task_1, ..."""
    return f"task_{index}"


@dataclass
class TaskChange:
    """A detected task change: one status on /dpa/task_change, named after its method."""

    method: str  # the detector that fired: "dynamics", "reward", "state_gmm", ...
    env_steps: int  # the sim's env-step count of the batch that made it fire
    step_id: int  # that batch's step id
    from_task: str  # the detector's label of the task it left ("task_0", ...)
    to_task: str  # its label of the new task: a new one, or one it recognises
    score: float  # the test statistic when it fired
    threshold: float  # what the statistic had to exceed


FLIP = "flip"
RECOVERY = "recovery"


@dataclass
class FlipEvent:
    """One env fell onto its head or back (kind "flip") or got up again ("recovery")."""

    kind: str  # FLIP or RECOVERY
    env: int
    env_steps: int  # the sim's env-step count of the batch that confirmed it
    step_id: int
    pitch: float  # torso pitch (rad) at that batch
    steps: int  # flip: steps the criterion held; recovery: steps spent flipped
    task: str  # the sim's task in that batch


@dataclass
class PPOStats:
    """What one PPO update optimised and measured (None: not measured, e.g. an update skipped)."""

    policy_loss: float | None  # every loss term: the mean over all minibatches of all epochs
    value_loss: float | None
    entropy: float | None
    kl_anchor: float | None  # the (anchor-summed) penalty the optimiser saw
    approx_kl: float | None  # KL(old || new), Schulman's k3 estimator
    clip_fraction: float | None
    kl_anchor_before: float | None  # on the whole rollout, before the first gradient step
    kl_anchor_after: float | None  # on the whole rollout, after the last one
    num_anchors: int | None
    learning_rate: float | None
    explained_variance: float | None
    # Policy Consolidation: KL(acting || first hidden policy) on the whole rollout after the
    # last step, how far the acting policy is from its memory (None without a cascade)
    kl_hidden: float | None = None
    # online EWC: sum F (theta - theta*)^2, the minibatch mean (None: no Fisher yet, or no EWC)
    ewc_penalty: float | None = None
    # behaviour-cloning replay: KL(anchor || policy) at replayed states, the minibatch mean
    kl_replay: float | None = None

    @classmethod
    def skipped(cls) -> PPOStats:
        """The stats of an update that was not made: nothing was optimised or measured."""
        return cls(**{f.name: None for f in dataclasses.fields(cls)})


@dataclass
class UpdateStats(PPOStats):
    """One PPO update of the learner: a row of metrics.jsonl and a status on /dpa/learner/stats."""

    update: int = 0
    env_steps: int = 0  # env-steps of training when the update was made
    task: str = ""  # the task the rollout was gathered on (the learner's label)
    episode_return_mean: float | None = None  # training episodes finished in this rollout
    episodes: int = 0
    good_return_mean: float | None = None  # IsGoodPolicy's estimate for the task
    anchors: str = ""  # ids of the anchors penalised, comma-separated
    saved_anchor: str = ""  # the id this update was stored under as a candidate ("" none)
    flip_rate: float = 0.0  # share of the rollout's env-steps fallen or flipped
    warm_started: bool = False  # the rollout flipped and was dropped (warm start)
    anchor_lambda: float = 0.0  # lambda(t) of this update
    env_steps_per_s: float = 0.0  # since the last update (a machine measure, not learning)
    wall_s: float = 0.0  # since the learner started (idem)

    def as_row(self) -> dict:
        """The metrics.jsonl row."""
        return record_row(self)


def record_state(record: Any) -> dict:
    """A record's fields by name, values as they are (NumPy arrays stay arrays): what a
    checkpoint stores. `Type(**record_state(r))` rebuilds it."""
    return {f.name: getattr(record, f.name) for f in dataclasses.fields(record)}


def record_row(record: Any) -> dict:
    """A flat record as one JSON object: strict JSON has no NaN, so what is not finite is null."""
    return {
        k: None if isinstance(v, float) and not math.isfinite(v) else v
        for k, v in dataclasses.asdict(record).items()
    }


# Fields of UpdateStats that measure the machine, not the learning (left out when comparing runs).
TIMING_FIELDS = ("env_steps_per_s", "wall_s")


@dataclass
class PolicyWeights:
    """A policy as the learner publishes it for evaluation: its tensors and where it stood.

    `tensors` are the actor-critic's state dict (weights and observation-normaliser
    statistics) as NumPy arrays; the rest says which policy this is, and seeds its evaluation.
    """

    eval_index: int  # 0, 1, 2, ...: the learner's count of policies published
    env_steps: int  # training env-steps when it was published
    update: int  # the PPO update it came from
    task: str  # the task being trained (the learner's label)
    seed: int  # the run's seed
    tensors: dict[str, np.ndarray] = field(default_factory=dict)
    final: bool = False  # the run's last policy (the evaluator films it)


@dataclass
class EvalResult:
    """One evaluation of one policy on one task's body: a status on /dpa/eval."""

    eval_index: int  # of the policy (PolicyWeights.eval_index)
    env_steps: int  # training env-steps of the policy
    update: int
    trained_task: str  # the task being trained when the policy was published
    task: str  # the body it was evaluated on
    deterministic: bool  # the mean action (True) or sampled actions
    episodes: int
    return_mean: float  # the episode return with the sim's reward (shaped when it is)
    return_std: float  # population std over the episodes
    return_min: float
    return_max: float
    unshaped_return_mean: float  # the robot's Gymnasium return: the unshaped parts
    flipped_share: float  # episodes with any step on head or back / episodes


@dataclass
class Recheck:
    """One `dpa recheck` of an archived cell: its trial file rerun for its first env-steps,
    every evaluation made before then compared with the archived one."""

    steps: int  # env-steps of the rerun
    compared: int  # archived evaluations before `steps` (every task's)
    first_difference: str  # '' when the rerun gave every one of them, field for field
    machines: list[str]  # the rerun's, from its run.json: CPU and float kernels
    commit: str  # of the code that reran it

    @property
    def same(self) -> bool:
        return self.compared > 0 and not self.first_difference
