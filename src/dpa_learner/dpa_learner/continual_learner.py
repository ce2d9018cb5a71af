"""The continual learner without ROS: step batches in, action batches out.

`on_batch` is all a driver calls, in-process (`dpa train`) or from learner_node over DDS,
so both see the same sequence of batches and, with the same seed, give the same numbers.

One PPO update per `ppo.num_steps` batches. On the way it
* keeps per-env episode returns and feeds finished episodes to IsGoodPolicy;
* after each update, saves the policy as an anchor candidate of the current task when it
  is good (the store keeps the best few per task);
* on a task change (the batch's ground-truth task: the oracle setting), takes the best
  candidate of the task it leaves as the anchor (or all tasks' best with combine = 'sum'),
  and restarts lambda(t)'s clock.
"""

from __future__ import annotations

import copy
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from dpa_learner.anchor_schedule import AnchorSchedule
from dpa_learner.anchor_store import AnchorStore, AnchorStoreError
from dpa_learner.atomic_file import write_atomic
from dpa_learner.config import LearnerConfig
from dpa_learner.good_policy import IsGoodPolicy
from dpa_learner.ppo import PPO
from dpa_learner.reward_scaler import RewardScaler
from dpa_learner.rollout_buffer import RolloutBuffer
from dpa_learner.snapshot import PolicySnapshot
from dpa_msgs_py.records import StepBatch

log = logging.getLogger(__name__)
OBS_DIM, ACT_DIM = 17, 6
# Fields of a metrics row that measure the machine, not the learning (left out when comparing runs).
TIMING_FIELDS = ("env_steps_per_s", "wall_s")


@dataclass
class _Pending:
    """What the learner did at the last batch, waiting for the batch that answers it."""

    obs: np.ndarray
    actions: np.ndarray
    log_probs: np.ndarray
    values: np.ndarray


class ContinualLearner:
    def __init__(
        self,
        config: LearnerConfig,
        num_envs: int,
        store_dir: str | Path,
        on_metrics: Callable[[dict], None] | None = None,
        checkpoint_path: str | Path | None = None,
    ) -> None:
        config.validate()
        self.config = config
        self.num_envs = num_envs
        torch.set_num_threads(config.torch_threads)
        torch.manual_seed(config.ppo.seed)
        self.ppo = PPO(OBS_DIM, ACT_DIM, config.ppo)
        self.buffer = RolloutBuffer(config.ppo.num_steps, num_envs, OBS_DIM, ACT_DIM)
        self.generator = torch.Generator().manual_seed(config.ppo.seed)
        self.reward_scaler = RewardScaler(num_envs, config.ppo.gamma, config.ppo.reward_clip)
        self.store = AnchorStore(store_dir, max_per_task=config.anchor.max_per_task)
        self.good = IsGoodPolicy.from_config(config.anchor)
        self.schedule = AnchorSchedule.from_config(config.anchor)
        self.on_metrics = on_metrics or (lambda row: None)
        self.checkpoint_path = checkpoint_path  # written after every update (when given)

        self.task = ""
        self.anchors: list[PolicySnapshot] = []
        self.anchor_ids: list[str] = []
        self.env_steps = 0
        self.steps_since_switch = 0
        self.updates = 0
        self._pending: _Pending | None = None
        self._returns = np.zeros(num_envs)
        self._finished: list[float] = []          # returns of episodes finished in this rollout
        self._t_start = self._t_update = time.monotonic()
        self._steps_at_update = 0
        # Envs whose running episode began before a resume: its return is partial, not counted.
        self._partial = np.zeros(num_envs, dtype=bool)
        self._flip_steps = 0                      # env-steps flipped in this rollout
        self._pre_flip: dict | None = None        # policy and optimiser after the last flip-free rollout

    @property
    def done(self) -> bool:
        return self.env_steps >= self.config.total_env_steps

    # --- the one entry point ---------------------------------------------------------------

    def on_batch(self, batch: StepBatch) -> np.ndarray:
        """Digest one batch from the sim; return the actions (N, 6) to answer it with."""
        if batch.num_envs != self.num_envs:
            raise ValueError(f"batch has {batch.num_envs} envs, the learner was built for {self.num_envs}")
        if batch.is_reset:
            self._cut_last_row()
        elif self._pending is not None:
            self._record(batch)
        if self.buffer.full:  # before any switch: this rollout was gathered on the old task
            self._update(batch.obs)
        if batch.task != self.task:
            self._switch_task(batch.task)
        actions, log_probs, values = self.ppo.policy.act(batch.obs, self.generator)
        self._pending = _Pending(batch.obs.copy(), actions, log_probs, values)
        # float64, as they travel in an action message: the sim's control cost is taken in
        # the actions' own precision, so in-process and ROS runs must hand over the same type.
        return np.clip(actions, -1.0, 1.0).astype(np.float64)

    # --- transitions ------------------------------------------------------------------------

    def _value(self, obs: np.ndarray) -> np.ndarray:
        with torch.no_grad():
            return self.ppo.policy.value(torch.as_tensor(obs, dtype=torch.float32)).numpy()

    def _record(self, batch: StepBatch) -> None:
        p = self._pending
        final_values = self._value(batch.final_obs) if batch.truncated.any() else np.zeros(self.num_envs)
        rewards = batch.reward
        if self.config.ppo.reward_scaling:
            rewards = self.reward_scaler.scale(batch.reward, batch.done)
        self.buffer.add(p.obs, p.actions, p.log_probs, p.values, rewards, batch.terminated,
                        batch.truncated, final_values)
        self.env_steps += self.num_envs
        self.steps_since_switch += self.num_envs
        self._flip_steps += int(batch.flipped.sum())
        self._returns += batch.reward
        switched = batch.task != self.task  # these episodes were cut by the switch: not whole
        for i in np.flatnonzero(batch.done):
            if not switched and not self._partial[i]:
                self.good.update(self.task, float(self._returns[i]))
                self._finished.append(float(self._returns[i]))
            self._returns[i] = 0.0
            self._partial[i] = False
        self._pending = None

    def _cut_last_row(self) -> None:
        """The sim reset every env (service call): the last stored step's episodes were cut.

        The pending action was never applied; its observation is where those episodes stopped."""
        pending, self._pending = self._pending, None
        self._returns[:] = 0.0
        if self.buffer.step > 0 and pending is not None:
            t = self.buffer.step - 1
            ended = self.buffer.terminated[t] | self.buffer.truncated[t]
            values = torch.as_tensor(self._value(pending.obs))
            self.buffer.final_values[t] = torch.where(ended, self.buffer.final_values[t], values)
            self.buffer.truncated[t] |= ~self.buffer.terminated[t]

    # --- tasks and anchors ------------------------------------------------------------------

    def _switch_task(self, new_task: str) -> None:
        previous, self.task = self.task, new_task
        self.steps_since_switch = 0
        if not previous:
            return
        if self.config.anchor.combine == "sum":
            entries = [self.store.best(t) for t in {e.task for e in self.store.list()} if t != new_task]
        else:
            entries = [self.store.best(previous)]
        pinned = self.store.pinned
        if pinned is not None:
            entries = [pinned]
        self._load_anchors([e.id for e in entries if e is not None])

    def _load_anchors(self, ids: list[str]) -> None:
        """Load the anchors to penalise against; a broken weight file is skipped, with a warning."""
        self.anchors, self.anchor_ids = [], []
        for anchor_id in ids:
            try:
                self.anchors.append(self.store.get(anchor_id))
                self.anchor_ids.append(anchor_id)
            except (AnchorStoreError, KeyError) as err:
                log.warning("anchor %s cannot be used, going on without it: %s", anchor_id, err)

    def save_candidate(self) -> str:
        """Save the current policy as an anchor candidate of the current task; says what happened."""
        score = self.good.mean_return(self.task)
        if score is None:
            raise ValueError(f"no return estimate on {self.task or 'any task'} yet (fewer than "
                             f"{self.config.anchor.good_window} episodes); nothing saved")
        entry = self.store.add(self.ppo.snapshot(), self.task, self.env_steps, score)
        if entry is None:
            return f"not saved: {self.task} keeps {self.config.anchor.max_per_task} better anchors"
        return f"saved {entry.id} (task {entry.task}, score {entry.score:.1f}, env-step {entry.env_steps})"

    def _update(self, next_obs: np.ndarray) -> None:
        self.buffer.compute_advantages(self._value(next_obs), self.config.ppo.gamma, self.config.ppo.gae_lambda)
        self.ppo.set_progress(self.env_steps / self.config.total_env_steps)
        lam = self.schedule(self.steps_since_switch) if self.anchors else 0.0
        flip_rate = self._flip_steps / (self.buffer.num_steps * self.num_envs)
        warm_started = False
        if self.config.warm_start.enabled and flip_rate > self.config.warm_start.rate_limit and self._pre_flip:
            # This rollout flipped: forget it and go on from the last policy that did not.
            self.ppo.policy.load_state_dict(self._pre_flip["policy"])
            self.ppo.optimizer.load_state_dict(self._pre_flip["optimizer"])
            warm_started = True
        stats = self.ppo.update(self.buffer, self.anchors, lam) if not warm_started else self._skipped_stats(lam)
        if self.config.warm_start.enabled and flip_rate <= self.config.warm_start.rate_limit:
            self._pre_flip = {"policy": copy.deepcopy(self.ppo.policy.state_dict()),
                              "optimizer": copy.deepcopy(self.ppo.optimizer.state_dict())}
        self._flip_steps = 0
        self.buffer.clear()
        self.updates += 1
        saved = ""
        if self.good.is_good(self.task):
            entry = self.store.add(self.ppo.snapshot(), self.task, self.env_steps, self.good.mean_return(self.task))
            saved = entry.id if entry is not None else ""
        now = time.monotonic()
        row = {
            "update": self.updates,
            "env_steps": self.env_steps,
            "task": self.task,
            "episode_return_mean": float(np.mean(self._finished)) if self._finished else None,
            "episodes": len(self._finished),
            "good_return_mean": self.good.mean_return(self.task),
            "anchors": ",".join(self.anchor_ids),
            "saved_anchor": saved,
            "flip_rate": flip_rate,
            "warm_started": warm_started,
            **stats,
            "env_steps_per_s": (self.env_steps - self._steps_at_update) / max(now - self._t_update, 1e-9),
            "wall_s": now - self._t_start,
        }
        # Strict JSON has no NaN: what could not be measured is null.
        row = {k: None if isinstance(v, float) and not math.isfinite(v) else v for k, v in row.items()}
        self._finished = []
        self._t_update, self._steps_at_update = now, self.env_steps
        self.on_metrics(row)
        if self.checkpoint_path is not None:
            self.checkpoint(self.checkpoint_path)

    @staticmethod
    def _skipped_stats(lam: float) -> dict[str, float]:
        """The stats row of an update that was not made (NaN losses: nothing was optimised)."""
        nan = float("nan")
        return {"policy_loss": nan, "value_loss": nan, "entropy": nan, "kl_anchor": nan, "approx_kl": nan,
                "clip_fraction": nan, "kl_anchor_before": nan, "kl_anchor_after": nan, "lambda": lam,
                "num_anchors": nan, "learning_rate": nan, "explained_variance": nan}

    # --- checkpoints ------------------------------------------------------------------------

    def checkpoint(self, path: str | Path) -> None:
        """Everything needed to go on after a crash, taken between rollouts (the buffer is empty)."""
        state = {
            "num_envs": self.num_envs,
            "policy": self.ppo.policy.state_dict(),
            "optimizer": self.ppo.optimizer.state_dict(),
            "shuffle_rng": self.ppo.shuffle_generator.get_state(),
            "act_rng": self.generator.get_state(),
            "reward_scaler": self.reward_scaler.state_dict(),
            "task": self.task,
            "anchor_ids": list(self.anchor_ids),
            "counters": torch.tensor([self.env_steps, self.steps_since_switch, self.updates]),
            "good_returns": {task: list(r) for task, r in self.good._returns.items()},
        }
        write_atomic(Path(path), lambda f: torch.save(state, f))

    def resume(self, path: str | Path) -> None:
        """Go on from a checkpoint (loaded as tensors and plain data only, never code)."""
        state = torch.load(path, map_location="cpu", weights_only=True)
        if state["num_envs"] != self.num_envs:
            raise ValueError(f"checkpoint {path} is for {state['num_envs']} envs, the sim has {self.num_envs}")
        self.ppo.policy.load_state_dict(state["policy"])
        self.ppo.optimizer.load_state_dict(state["optimizer"])
        self.ppo.shuffle_generator.set_state(state["shuffle_rng"])
        self.generator.set_state(state["act_rng"])
        self.reward_scaler.load_state_dict(state["reward_scaler"])
        self.task = state["task"]
        self._load_anchors(list(state["anchor_ids"]))
        self.env_steps, self.steps_since_switch, self.updates = (int(v) for v in state["counters"])
        for task, returns in state["good_returns"].items():
            for r in returns:
                self.good.update(task, r)
        self.buffer.clear()
        self._pending = None
        self._partial[:] = True
        self._steps_at_update = self.env_steps
