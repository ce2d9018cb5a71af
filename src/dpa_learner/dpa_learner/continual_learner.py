"""The continual learner without ROS: step batches in, action batches out.

`on_batch` is all a driver calls, in-process (`dpa train`) or from learner_node over DDS,
so both see the same sequence of batches and, with the same seed, give the same numbers.
(learner_node calls its two halves, `act` and `digest`, with the publishing of the actions
in between.)

One PPO update per `ppo.num_steps` batches. On the way it
* keeps per-env episode returns and feeds finished episodes to IsGoodPolicy;
* keeps good policies as anchor candidates of the current task (the store keeps the best
  few per task). With `eval_every` = 0, a candidate is the policy after any update whose
  mean training return (IsGoodPolicy) reaches tau and differs from the last one stored.
  With `eval_every` > 0, every `eval_every` env-steps, at a task switch (the policy that
  ends the block: what continual-learning metrics call the end of that task's training) and
  at the end, the policy goes out through `on_policy` for evaluation; when its
  deterministic evaluation on the task being trained comes back (`on_eval`), that return is
  its score (the expected return of that very
  policy). Only that task's evaluation is used: choosing anchors by another body's return
  would use what continual learning must not see;
* on a task change (the batch's ground-truth task: the oracle setting), restarts lambda(t)'s
  clock and, at the next update (the first the anchor acts in), takes the best candidate of
  the task it left as the anchor (or all tasks' best with combine = 'sum'). A driver whose
  evaluations come back later (over DDS) asks `must_wait(batch)` before that update.
"""

from __future__ import annotations

import copy
import dataclasses
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from dpa_learner.anchor_schedule import AnchorSchedule
from dpa_learner.anchor_store import AnchorStore, AnchorStoreError
from dpa_learner.config import LearnerConfig
from dpa_learner.good_policy import IsGoodPolicy
from dpa_learner.loss_terms import method_sections
from dpa_learner.policy import ActionSample
from dpa_learner.ppo import PPO
from dpa_learner.reward_scaler import RewardScaler
from dpa_learner.rollout_buffer import RolloutBuffer
from dpa_learner.snapshot import PolicySnapshot
from dpa_msgs_py.policy_codec import policy_to_bytes
from dpa_msgs_py.record_log import last_rows
from dpa_msgs_py.records import BatchShape, EvalResult, PolicyWeights, PPOStats, StepBatch, UpdateStats
from dpa_runtime import float_kernels
from dpa_runtime.atomic_file import write_atomic
from dpa_runtime.state_file import Restored, read_torch, restore, save_torch

log = logging.getLogger(__name__)


@dataclass
class _Pending:
    """What the learner did at the last batch, waiting for the batch that answers it."""

    obs: np.ndarray
    actions: np.ndarray
    log_probs: np.ndarray
    values: np.ndarray


@dataclass
class _Candidate:
    """A published policy whose evaluation will decide whether it becomes an anchor candidate."""

    snapshot: PolicySnapshot
    task: str
    env_steps: int


# on_policy's answer: will this policy's evaluation come back through on_eval?
PolicySink = Callable[[PolicyWeights], bool]


class ContinualLearner:
    def __init__(
        self,
        config: LearnerConfig,
        shape: BatchShape,
        store_dir: str | Path,
        on_metrics: Callable[[UpdateStats], None] | None = None,
        checkpoint_path: str | Path | None = None,
        on_policy: PolicySink | None = None,
    ) -> None:
        config.validate()
        self.config = config
        self.shape = shape  # the sim's batches: N envs, obs and action widths (from their layout)
        self.num_envs = num_envs = shape.num_envs
        float_kernels.use(config.float_kernels)  # before this process's first torch operation
        torch.set_num_threads(config.torch_threads)
        torch.manual_seed(config.ppo.seed)
        self.ppo = PPO(shape.obs_dim, shape.act_dim, config.ppo, method_sections(config), config.policy_tasks)
        # (what the policy is given: the state, and with task_input the task's one-hot)
        self.buffer = RolloutBuffer(config.ppo.num_steps, num_envs, self.ppo.policy.input_dim, shape.act_dim)
        self.generator = torch.Generator().manual_seed(config.ppo.seed)
        self.reward_scaler = RewardScaler(num_envs, config.ppo.gamma, config.ppo.reward_clip)
        self.store = AnchorStore(store_dir, max_per_task=config.anchor.max_per_task)
        self.good = IsGoodPolicy.from_config(config.anchor)
        self.schedule = AnchorSchedule.from_config(config.anchor)
        self.on_metrics = on_metrics or (lambda row: None)
        self.checkpoint_path = checkpoint_path  # written after every update (when given)
        self.on_policy = on_policy or (lambda weights: False)

        self.task = ""
        self.anchors: list[PolicySnapshot] = []
        self.anchor_ids: list[str] = []
        self.anchor_tasks: list[str] = []  # the task each anchor was good at
        self.env_steps = 0
        self.steps_since_switch = 0
        self.updates = 0
        self._pending: _Pending | None = None  # the last actions sent, waiting for their outcome
        self._completing: StepBatch | None = None  # a batch whose bookkeeping `digest` does
        self._sent: tuple[np.ndarray, ActionSample] | None = None  # the observations and actions sent for it
        self._returns = np.zeros(num_envs)
        self._finished: list[float] = []  # returns of episodes finished in this rollout
        self._t_start = self._t_update = time.monotonic()
        self._steps_at_update = 0
        # Envs whose running episode began before a resume: its return is partial, not counted.
        self._partial = np.zeros(num_envs, dtype=bool)
        self._flip_steps = 0  # env-steps flipped in this rollout
        self._pre_flip: dict | None = None  # the learning state that gathered the last upright rollout
        self.eval_index = 0  # policies published for evaluation so far
        self._next_eval_at = config.eval_every
        self._published_update = -1  # the update whose policy went out last (never twice)
        self._candidates: dict[int, _Candidate] = {}  # by eval index, until their evaluation is back
        self._anchors_due: str | None = None  # the task left at a switch: its anchor is chosen next update
        self._last_scores: dict[str, float] = {}  # per task, the score of the last candidate stored

    @property
    def done(self) -> bool:
        return self.env_steps >= self.config.total_env_steps

    # --- the entry points ---------------------------------------------------------------------

    def on_batch(self, batch: StepBatch) -> np.ndarray:
        """Digest one batch from the sim; return the actions (N, act_dim) to answer it with."""
        actions = self.act(batch)
        self.digest()
        return actions

    def act(self, batch: StepBatch) -> np.ndarray:
        """The actions (N, act_dim) that answer `batch`, with only the work they depend on.

        The rest (their log-probs and values, the transition `batch` completes, a task
        switch) waits for `digest`, which a driver calls once the actions are on their way,
        so that it overlaps the sim's physics. Whatever a driver leaves undigested is digested
        here first: calling `act` alone gives the same numbers."""
        self.digest()
        if batch.shape != self.shape:
            raise ValueError(f"batch has shape {batch.shape}, the learner was built for {self.shape}")
        if batch.is_reset:
            self._cut_last_row()
        self._completing = batch
        if self._pending is None or batch.is_reset or self.buffer.step + 1 == self.buffer.num_steps:
            # This batch ends the rollout: its actions are the updated policy's. (And with
            # nothing to record, a task switch costs nothing to do now.)
            self.digest()
        obs = self.ppo.policy.with_task(batch.obs, batch.task)
        sample = self.ppo.policy.sample(obs, self.generator)
        self._sent = (obs.copy(), sample)
        # float64, as they travel in an action message: the sim's control cost is taken in
        # the actions' own precision, so in-process and ROS runs must hand over the same type.
        return np.clip(sample.actions.numpy(), -1.0, 1.0).astype(np.float64)

    def digest(self) -> None:
        """The bookkeeping of the last `act`: record the transition its batch completed, update
        when that filled the rollout, switch task when the batch is on another; then the
        log-probs and values of the actions just sent."""
        batch, self._completing = self._completing, None
        if batch is not None:
            if self._pending is not None and not batch.is_reset:
                self._record(batch)
            if self.buffer.full:  # before any switch: this rollout was gathered on the old task
                self._update(self.ppo.policy.with_task(batch.obs, self.task))
            if batch.task != self.task:
                self._switch_task(batch.task)
        sent, self._sent = self._sent, None
        if sent is not None:
            obs, sample = sent
            self._pending = _Pending(obs, sample.actions.numpy(), *self.ppo.policy.log_prob_and_value(sample))

    # --- transitions ------------------------------------------------------------------------

    def _value(self, obs: np.ndarray) -> np.ndarray:
        """V at policy inputs (the state, and the task's one-hot when the policy sees it)."""
        with torch.no_grad():
            return self.ppo.policy.value(torch.as_tensor(obs, dtype=torch.float32)).numpy()

    def _record(self, batch: StepBatch) -> None:
        p = self._pending
        if batch.truncated.any():  # the episodes the rollout's task ran, cut by the time limit
            final_values = self._value(self.ppo.policy.with_task(batch.final_obs, self.task))
        else:
            final_values = np.zeros(self.num_envs)
        rewards = batch.reward
        if self.config.ppo.reward_scaling:
            rewards = self.reward_scaler.scale(batch.reward, batch.done)
        self.buffer.add(
            p.obs, p.actions, p.log_probs, p.values, rewards, batch.terminated, batch.truncated, final_values
        )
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
        self.schedule.restart()
        if previous:
            self._anchors_due = previous  # chosen at the next update, when the anchor starts to act
            if self.config.eval_every and self._published_update != self.updates:
                self._publish_for(previous)  # trained on `previous` only: the end of its block

    def must_wait(self, batch: StepBatch) -> bool:
        """True when this batch would start an update that must choose an anchor while some
        candidates of the task left are still being evaluated: hand it over after `on_eval`
        (or `stop_waiting`)."""
        if self._anchors_due is None or not any(
            c.task == self._anchors_due for c in self._candidates.values()
        ):
            return False
        fills = self._pending is not None and not batch.is_reset
        return self.buffer.step + fills >= self.buffer.num_steps

    def stop_waiting(self) -> list[int]:
        """Give up on the evaluations not back yet (an evaluator that died); their eval indices."""
        gone, self._candidates = sorted(self._candidates), {}
        return gone

    def on_eval(self, result: EvalResult) -> str:
        """An evaluation came back: a published policy's own return on the task it was trained on
        makes it an anchor candidate when it reaches tau. Says what happened."""
        candidate = self._candidates.get(result.eval_index)
        if candidate is None or not result.deterministic or result.task != candidate.task:
            return ""  # another body, the stochastic policy, or a policy not waited for
        del self._candidates[result.eval_index]
        return self._offer(candidate.snapshot, candidate.task, candidate.env_steps, result.return_mean)

    def _offer(self, snapshot: PolicySnapshot, task: str, env_steps: int, score: float) -> str:
        """Store a candidate that is good (score >= tau) and not scored as the last one stored."""
        if score < self.good.threshold(task) or self._last_scores.get(task) == score:
            return ""
        entry = self.store.add(snapshot, task, env_steps, score)
        if entry is None:
            return ""
        self._last_scores[task] = score
        return entry.id

    def _choose_anchors(self, previous: str) -> None:
        if self.config.anchor.combine == "sum":
            entries = [self.store.best(t) for t in {e.task for e in self.store.list()} if t != self.task]
        else:
            entries = [self.store.best(previous)]
        pinned = self.store.pinned
        if pinned is not None:
            entries = [pinned]
        self._load_anchors([e.id for e in entries if e is not None])

    def _load_anchors(self, ids: list[str], strict: bool = False) -> None:
        """Load the anchors to penalise against; a broken weight file is skipped, with a
        warning. `strict` (a resume, which must go on as the run was): AnchorStoreError for a
        broken weight file, ValueError for an anchor the store does not have."""
        self.anchors, self.anchor_ids, self.anchor_tasks = [], [], []
        tasks = {e.id: e.task for e in self.store.list()}
        for anchor_id in ids:
            if strict and anchor_id not in tasks:
                raise ValueError(f"its anchor {anchor_id} is not in the anchor store")
            try:
                snapshot, task = self.store.get(anchor_id), tasks[anchor_id]
            except (AnchorStoreError, KeyError) as err:
                if strict:
                    raise
                log.warning("anchor %s cannot be used, going on without it: %s", anchor_id, err)
                continue
            self.anchors.append(snapshot)
            self.anchor_ids.append(anchor_id)
            self.anchor_tasks.append(task)

    def save_candidate(self) -> str:
        """Save the current policy as an anchor candidate of the current task; says what happened."""
        score = self.good.mean_return(self.task)
        if score is None:
            raise ValueError(
                f"no return estimate on {self.task or 'any task'} yet (fewer than "
                f"{self.config.anchor.good_window} episodes); nothing saved"
            )
        entry = self.store.add(self.ppo.snapshot(), self.task, self.env_steps, score)
        if entry is None:
            return f"not saved: {self.task} keeps {self.config.anchor.max_per_task} better anchors"
        return f"saved {entry.id} (task {entry.task}, score {entry.score:.1f}, env-step {entry.env_steps})"

    def _publish(self) -> bool | None:
        """The policy out for evaluation, every `eval_every` env-steps and at the end. None: not
        at this update; True: its evaluation will come back to score it as a candidate (oracle
        task labels only: the evaluator knows the bodies by the sim's names); False: it will not."""
        every = self.config.eval_every
        # The run stops mid-rollout once it has its env-steps: the last update is the one after
        # which a whole rollout no longer fits.
        last = self.env_steps + self.buffer.num_steps * self.num_envs > self.config.total_env_steps
        if not every or (self.env_steps < self._next_eval_at and not last):
            return None
        self._next_eval_at = (self.env_steps // every + 1) * every
        return self._publish_for(self.task, final=last)

    def policy_weights(self, task: str | None = None) -> PolicyWeights:
        """The current policy (weights and observation statistics) as trained on `task`
        (default: the current one), numbered as the next evaluation."""
        tensors = {k: v.detach().numpy().copy() for k, v in self.ppo.policy.state_dict().items()}
        task = self.task if task is None else task
        return PolicyWeights(
            self.eval_index, self.env_steps, self.updates, task, self.config.ppo.seed, tensors
        )

    def save_policy(self, path: str | Path) -> None:
        """The current policy to a safetensors file (`contract.POLICY_FILE`), atomically: what
        `dpa watch` shows and `dpa archive` keeps of a finished run."""
        data = policy_to_bytes(self.policy_weights())
        write_atomic(Path(path), lambda f: f.write(data))

    def _publish_for(self, task: str, final: bool = False) -> bool:
        """Publish the current policy as trained on `task` (the run's last with `final`); True if
        its evaluation will come back."""
        weights = dataclasses.replace(self.policy_weights(task), final=final)
        evaluated = self.on_policy(weights) and self.config.task_source == "oracle"
        if evaluated:
            self._candidates[self.eval_index] = _Candidate(self.ppo.snapshot(), task, self.env_steps)
        self.eval_index += 1
        self._published_update = self.updates
        return evaluated

    def _update(self, next_obs: np.ndarray) -> None:
        if self._anchors_due is not None:
            self._choose_anchors(self._anchors_due)
            self._anchors_due = None
        self.buffer.compute_advantages(
            self._value(next_obs), self.config.ppo.gamma, self.config.ppo.gae_lambda
        )
        self.ppo.set_progress(self.env_steps / self.config.total_env_steps)
        lam = self.schedule(self.steps_since_switch) if self.anchors else 0.0
        flip_rate = self._flip_steps / (self.buffer.num_steps * self.num_envs)
        warm_started = False
        if self.config.warm_start.enabled:
            if flip_rate <= self.config.warm_start.rate_limit:
                # The policy that gathered this rollout ran upright: the one to go back to,
                # taken before this update (whose result has not been seen to run yet).
                self._pre_flip = self._learning_state()
            elif self._pre_flip:
                # This rollout flipped: forget it, and the update that made its policy.
                self._restore_learning_state(self._pre_flip)
                warm_started = True
        stats = (
            self.ppo.update(self.buffer, self.anchors, lam, self.anchor_tasks, self.task)
            if not warm_started
            else PPOStats.skipped()
        )
        if self.anchors:
            self.schedule.observe(stats.kl_anchor_after)
        self._flip_steps = 0
        self.buffer.clear()
        self.updates += 1
        saved = ""
        published = self._publish()
        # Without evaluation every update offers a candidate; with it, every published policy
        # does, and is scored by its training return only when no evaluation will come back.
        if not self.config.eval_every or published is False:
            score = self.good.mean_return(self.task)
            if score is not None:
                saved = self._offer(self.ppo.snapshot(), self.task, self.env_steps, score)
        now = time.monotonic()
        row = UpdateStats(
            **vars(stats),
            update=self.updates,
            env_steps=self.env_steps,
            task=self.task,
            episode_return_mean=float(np.mean(self._finished)) if self._finished else None,
            episodes=len(self._finished),
            good_return_mean=self.good.mean_return(self.task),
            anchors=",".join(self.anchor_ids),
            saved_anchor=saved,
            flip_rate=flip_rate,
            warm_started=warm_started,
            anchor_lambda=lam,
            env_steps_per_s=(self.env_steps - self._steps_at_update) / max(now - self._t_update, 1e-9),
            wall_s=now - self._t_start,
        )
        self._finished = []
        self._t_update, self._steps_at_update = now, self.env_steps
        self.on_metrics(row)
        if self.checkpoint_path is not None:
            self.checkpoint(self.checkpoint_path)

    def _learning_state(self) -> dict:
        """A copy of what an update changes: the policy (with its observation statistics),
        the optimiser and the consolidation cascade."""
        cascade = None if self.ppo.cascade is None else self.ppo.cascade.checkpoint_state()
        return copy.deepcopy(
            {
                "policy": self.ppo.policy.state_dict(),
                "optimizer": self.ppo.optimizer.state_dict(),
                "cascade": cascade,
            }
        )

    def _restore_learning_state(self, state: dict) -> None:
        self.ppo.policy.load_state_dict(state["policy"])
        self.ppo.optimizer.load_state_dict(state["optimizer"])
        if state.get("cascade") is not None:  # absent in checkpoints from before the cascade
            self.ppo.cascade.load_checkpoint_state(state["cascade"])

    # --- checkpoints ------------------------------------------------------------------------

    def state_dict(self) -> dict:
        """Everything the learning depends on, as tensors and plain data, taken between
        rollouts (the buffer is empty): with `in_flight`, the actions sent for the sim's next
        batch and the episodes under way too, which make a resume exact."""
        if self.buffer.step or self._completing is not None or self._sent is not None:
            raise RuntimeError("a learner's state is taken between rollouts, with every batch digested")
        pending = (
            None if self._pending is None else {k: torch.as_tensor(v) for k, v in vars(self._pending).items()}
        )
        return {
            "num_envs": self.num_envs,
            "policy": self.ppo.policy.state_dict(),
            "optimizer": self.ppo.optimizer.state_dict(),
            "shuffle_rng": self.ppo.shuffle_generator.get_state(),
            "act_rng": self.generator.get_state(),
            "reward_scaler": self.reward_scaler.state_dict(),
            "task": self.task,
            "anchor_ids": list(self.anchor_ids),
            "counters": torch.tensor([self.env_steps, self.steps_since_switch, self.updates]),
            "eval_counters": torch.tensor([self.eval_index, self._next_eval_at, self._published_update]),
            "anchors_due": self._anchors_due or "",
            "anchor_lambda": self.schedule.lam,
            "good_returns": {task: list(r) for task, r in self.good._returns.items()},
            "last_scores": dict(self._last_scores),
            "pre_flip": self._pre_flip,
            "cascade": None if self.ppo.cascade is None else self.ppo.cascade.checkpoint_state(),
            # the anchoring methods' own state across updates (EWC's Fisher, replay's reservoir)
            "methods": {
                name: state
                for name, term in self.ppo.methods_by_name.items()
                if (state := term.checkpoint_state()) is not None
            },
            "in_flight": {
                "pending": pending,
                "returns": torch.as_tensor(self._returns),
                "partial": torch.as_tensor(self._partial),
                "finished": list(self._finished),
                "flip_steps": self._flip_steps,
            },
        }

    def load_state_dict(self, state: dict, in_flight: bool = True) -> None:
        """Go on from `state_dict()`. Without `in_flight` (a learner that restarts while the
        sim went on without it) the actions in flight are dropped and the episodes under way
        are not counted: they began before the restart."""
        if state["num_envs"] != self.num_envs:
            raise ValueError(f"checkpoint is for {state['num_envs']} envs, the sim has {self.num_envs}")
        cascade = state.get("cascade")  # absent in checkpoints from before Policy Consolidation
        if (cascade is None) != (self.ppo.cascade is None):
            have = "has no" if cascade is None else "has a"
            raise ValueError(
                f"checkpoint {have} consolidation cascade, the config says enabled: "
                f"{self.config.consolidation.enabled}"
            )
        self.ppo.policy.load_state_dict(state["policy"])
        self.ppo.optimizer.load_state_dict(state["optimizer"])
        if cascade is not None:
            self.ppo.cascade.load_checkpoint_state(cascade)
        methods = state.get("methods", {})  # absent in checkpoints from before EWC and replay
        for name, term in self.ppo.methods_by_name.items():
            if term.checkpoint_state() is not None:
                if name not in methods:
                    raise ValueError(f"checkpoint has no {name} state, the config enables {name}")
                term.load_checkpoint_state(methods[name])
        self.ppo.shuffle_generator.set_state(state["shuffle_rng"])
        self.generator.set_state(state["act_rng"])
        self.reward_scaler.load_state_dict(state["reward_scaler"])
        self.task = state["task"]
        self._load_anchors(list(state["anchor_ids"]), strict=True)
        self.env_steps, self.steps_since_switch, self.updates = (int(v) for v in state["counters"])
        self.eval_index, self._next_eval_at, self._published_update = (int(v) for v in state["eval_counters"])
        self._anchors_due = state["anchors_due"] or None  # candidates still in evaluation are lost
        self.schedule.lam = float(state["anchor_lambda"])
        for task, returns in state["good_returns"].items():
            for r in returns:
                self.good.update(task, r)
        self._last_scores = dict(state["last_scores"])
        self._pre_flip = state["pre_flip"]
        self.buffer.clear()
        self._completing, self._sent = None, None
        flight = state["in_flight"]
        if in_flight:
            pending = flight["pending"]
            self._pending = (
                None if pending is None else _Pending(**{k: v.numpy() for k, v in pending.items()})
            )
            self._returns = flight["returns"].numpy().copy()
            self._partial = flight["partial"].numpy().copy()
            self._finished = list(flight["finished"])
            self._flip_steps = int(flight["flip_steps"])
        else:
            self._pending = None
            self._partial[:] = True
        self._steps_at_update = self.env_steps

    def checkpoint(self, path: str | Path) -> None:
        """`state_dict()` to a file, atomically, the one before kept beside it (checkpoint.prev.pt)."""
        save_torch(Path(path), self.state_dict())

    def resume(self, path: str | Path) -> None:
        """Go on from a checkpoint file after a restart of the learner alone (the actions in
        flight are lost). StateFileError for a file that is not a learner checkpoint,
        ValueError for one of another run."""
        self.load_state_dict(read_checkpoint(Path(path)), in_flight=False)


CHECKPOINT_KEYS = ("num_envs", "policy", "optimizer", "counters", "anchor_ids", "in_flight")


def read_checkpoint(path: Path) -> dict:
    """A learner checkpoint's contents, as tensors and plain data; StateFileError when the file
    is not one."""
    return read_torch(path, "a learner checkpoint", CHECKPOINT_KEYS)


def restore_learner(
    checkpoint: Path, fresh: Callable[[], ContinualLearner]
) -> Restored[ContinualLearner] | None:
    """A learner restarted alone (learner_node) put where `checkpoint` left it, or the one
    before it when that cannot be used (`Restored` says which and why); None without either.
    `fresh()` builds each try anew (one that did not fit may have loaded half of itself).
    StateFileError when neither can be used, or when an anchor of the store cannot."""

    def resumed(state: dict) -> ContinualLearner:
        learner = fresh()
        learner.load_state_dict(state, in_flight=False)
        learner.store.check()  # a damaged anchor is found now, not at the switch that needs it
        return learner

    return restore(checkpoint, read_checkpoint, resumed)


def how_far_back(learner: ContinualLearner, metrics: Path) -> str:
    """Where a learner restored from an older checkpoint stands, against the last update
    logged in `metrics` (what a fallback costs: those updates are done again)."""
    logged = last_rows(metrics)
    here = f"env-step {learner.env_steps}, update {learner.updates}"
    if not logged or logged[-1].update <= learner.updates:
        return here
    updates, steps = logged[-1].update - learner.updates, logged[-1].env_steps - learner.env_steps
    return f"{here}: {updates} updates ({steps} env-steps) before the last one logged, done again"
