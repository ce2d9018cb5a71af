"""Task changes from the body's dynamics: a learned model of s' - s given (s, a), tested online.

A different body moves differently under the same action, so a model fitted on one body
mispredicts the other. Per detected task, the detector goes through four phases:

1. warm-up: a small MLP learns the state change s' - s from (s, a), with a second head for
   the log-variance of its own error in each state dimension;
2. calibration: fresh transitions are scored before they are learnt from, and the mean and
   sd of those scores become "what the model expects" on this task;
3. test: a one-sided CUSUM per channel on the standardised block scores. The model keeps
   learning slowly and the statistics follow a slow running mean, so the drift a learning
   policy causes is absorbed, while a body change (caught within a few thousand env-steps)
   is not;
4. confirm: when a CUSUM fires, the model is rolled back to a checkpoint from before the
   change (it kept learning during the detection delay) and a short window is scored under
   every stored task model, beside the batches the checkpoint kept from just before it
   (same policy, the body before the change). If another stored model fits, the stream
   went back to that task and its label is reused. If none fits and the current model
   still does, or fits the window about as well as those batches (drift while the policy
   learnt), it was a false alarm and nothing is reported. Otherwise it is a new task, and
   a copy of the closest model starts a new warm-up.

Scores. For a transition and a state dimension, with r the model's error (standardised
units) and v its predicted error variance there, the score is log(r^2 / v + floor): the
error is judged against what the model expects in that state, not against a fixed
threshold. The variance head learns from held-out transitions, so it expects large errors
where the model generalises badly (rare states, such as rolling onto the back), not only
where it fits badly.

Channels and blocks. A few chosen dimensions are a channel each, plus the mean over all
dimensions: which dimension shows a new body depends on the gait (forward velocity under
random actions or a running policy; the feet for a cheetah moving on its back). A block of
a few batches gets one score per channel: each env's mean, then the mean over the middle
half of the envs. Every env gets the new body at once, while a rare state (one cheetah
that does not flip, say) is reached by one env at a time: the trimmed mean sees the first
and shrugs off the second.
"""

from __future__ import annotations

import copy
import math
from collections import OrderedDict, deque
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import nn

from dpa_detector.change_detector import (
    FALSE_ALARM,
    KNOWN_TASK,
    NEW_TASK,
    AlarmDecision,
    ChangeDetector,
    TransitionTracker,
)
from dpa_detector.config import DynamicsDetectorConfig
from dpa_detector.sequential_test import Cusum
from dpa_msgs_py.records import StepBatch, TaskChange

WARMUP, CALIBRATE, TEST, CONFIRM = "warmup", "calibrate", "test", "confirm"

# The predicted log-variance is kept in a sane range, so a few perfect fits cannot make
# later errors look infinitely surprising.
_LOG_VAR_MIN, _LOG_VAR_MAX = -8.0, 6.0


def _tensor(array: np.ndarray) -> torch.Tensor:
    """A NumPy array for a state dict: checkpoints hold tensors and plain data only."""
    return torch.from_numpy(np.array(array, copy=True))


class BlockScores:
    """Turns per-transition scores into one score per channel for every `batches` batches.

    A block's score is, per channel, each env's mean score in the block, then the mean of
    those env means without the `trim` share at either end.
    """

    def __init__(self, batches: int, trim: float) -> None:
        self.batches, self.trim = batches, trim
        self.clear()

    def clear(self) -> None:
        self._sums: np.ndarray | None = None  # (num_envs, channels)
        self._counts = np.zeros(0)
        self._seen = 0
        self.steps = 0  # transitions in the block so far

    def add(self, scores: np.ndarray, envs: np.ndarray, num_envs: int) -> np.ndarray:
        """Add one batch's rows; returns the finished block's score, (1, channels), or (0, channels)."""
        if self._sums is None or self._sums.shape != (num_envs, scores.shape[1]):
            self.clear()  # a new set of envs: env i is not the same cheetah any more
            self._sums, self._counts = np.zeros((num_envs, scores.shape[1])), np.zeros(num_envs)
        np.add.at(self._sums, envs, scores)
        np.add.at(self._counts, envs, 1)
        self._seen += 1
        self.steps += len(scores)
        if self._seen < self.batches:
            return np.zeros((0, scores.shape[1]))
        present = self._counts > 0
        env_means = np.sort(self._sums[present] / self._counts[present, None], axis=0)
        cut = int(self.trim * len(env_means))
        block = env_means[cut : len(env_means) - cut].mean(axis=0, keepdims=True)
        self.clear()
        return block

    def state_dict(self) -> dict:
        sums = None if self._sums is None else _tensor(self._sums)
        return {"sums": sums, "counts": _tensor(self._counts), "seen": self._seen, "steps": self.steps}

    def load_state_dict(self, state: dict) -> None:
        self._sums = None if state["sums"] is None else state["sums"].numpy()
        self._counts, self._seen, self.steps = state["counts"].numpy(), state["seen"], state["steps"]


class ScoreStats:
    """Per-channel mean and sd of block scores: set from calibration, then a slow running average."""

    def __init__(self, blocks: np.ndarray, half_life_steps: float) -> None:
        self.mean = blocks.mean(axis=0)
        self.var = blocks.var(axis=0, ddof=1)
        self.half_life_steps = half_life_steps

    def z(self, blocks: np.ndarray) -> np.ndarray:
        return (blocks - self.mean) / np.sqrt(np.maximum(self.var, 1e-12))

    def update(self, block: np.ndarray, steps: int) -> None:
        alpha = 1.0 - 0.5 ** (steps / self.half_life_steps)
        delta = block - self.mean
        self.mean = self.mean + alpha * delta
        self.var = (1.0 - alpha) * (self.var + alpha * delta * delta)

    def state_dict(self) -> dict:
        return {"mean": _tensor(self.mean), "var": _tensor(self.var), "half_life_steps": self.half_life_steps}

    @classmethod
    def from_state_dict(cls, state: dict | None) -> ScoreStats | None:
        if state is None:
            return None
        stats = cls.__new__(cls)
        stats.mean, stats.var = state["mean"].numpy(), state["var"].numpy()
        stats.half_life_steps = state["half_life_steps"]
        return stats


@dataclass
class Rows:
    """One batch's usable transitions as model inputs (s, a) and targets s' - s."""

    x: torch.Tensor
    y: torch.Tensor
    envs: np.ndarray
    num_envs: int

    def state_dict(self) -> dict:
        return {"x": self.x, "y": self.y, "envs": _tensor(self.envs), "num_envs": self.num_envs}

    @classmethod
    def from_state_dict(cls, state: dict) -> Rows:
        return cls(state["x"], state["y"], state["envs"].numpy(), state["num_envs"])


@dataclass
class Checkpoint:
    """A model's weights and score statistics at one time, and the batches it had just seen
    (its task's transitions from before a change that came after)."""

    weights: dict[str, torch.Tensor]
    stats: ScoreStats | None
    rows: list[Rows] = field(default_factory=list)


class Replay:
    """A ring buffer of (x, y) rows; the oldest are overwritten first."""

    def __init__(self, capacity: int, x_dim: int, y_dim: int) -> None:
        self.x, self.y = torch.zeros(capacity, x_dim), torch.zeros(capacity, y_dim)
        self.capacity, self.size, self._next = capacity, 0, 0

    def add(self, x: torch.Tensor, y: torch.Tensor) -> None:
        x, y = x[-self.capacity :], y[-self.capacity :]
        idx = (self._next + torch.arange(len(x))) % self.capacity
        self.x[idx], self.y[idx] = x, y
        self._next = (self._next + len(x)) % self.capacity
        self.size = min(self.size + len(x), self.capacity)

    def sample(self, n: int, generator: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
        idx = torch.randint(0, self.size, (n,), generator=generator)
        return self.x[idx], self.y[idx]

    def state_dict(self) -> dict:  # only the filled rows: a young buffer is mostly zeros
        return {"x": self.x[: self.size].clone(), "y": self.y[: self.size].clone(), "next": self._next}

    def load_state_dict(self, state: dict) -> None:
        self.size, self._next = len(state["x"]), state["next"]
        self.x[: self.size], self.y[: self.size] = state["x"], state["y"]


class DynamicsModel:
    """One task's model of s' - s from (s, a), its replay, and the statistics of its scores.

    Inputs and targets are standardised with statistics gathered during the model's first
    warm-up and frozen after it (the weights only make sense with the scaling they learnt
    with); a copy for a new task keeps its parent's scaling.
    """

    def __init__(
        self,
        obs_dim: int,
        act_dim: int,
        score_dims: list[int],
        config: DynamicsDetectorConfig,
        generator: torch.Generator,
    ) -> None:
        self.obs_dim, self.act_dim, self.score_dims = obs_dim, act_dim, score_dims
        self.config = config
        self.generator = generator
        h, n_in = config.hidden_size, obs_dim + act_dim
        self.net = nn.Sequential(
            nn.Linear(n_in, h), nn.SiLU(), nn.Linear(h, h), nn.SiLU(), nn.Linear(h, 2 * obs_dim)
        )
        for layer in self.net:
            if isinstance(layer, nn.Linear):  # a private generator: same seed, same weights
                bound = 1.0 / math.sqrt(layer.in_features)
                nn.init.uniform_(layer.weight, -bound, bound, generator=generator)
                nn.init.uniform_(layer.bias, -bound, bound, generator=generator)
        self.optimizer = torch.optim.Adam(
            self.net.parameters(), lr=config.learning_rate, fused=True
        )  # fewer kernel calls
        # The mean head learns from `fit`; the variance head from `held_out`, which the mean
        # head never sees, so it learns how wrong the mean head is on new data.
        self.fit = Replay(config.buffer_size, n_in, obs_dim)
        self.held_out = Replay(config.buffer_size // config.holdout_every, n_in, obs_dim)
        self._rows_added = 0
        self._train_credit = 0
        # Running sums for the input and target scaling, until `freeze_scaling`.
        self._count = 0
        self._sums = [torch.zeros(n, dtype=torch.float64) for n in (n_in, n_in, obs_dim, obs_dim)]
        self.frozen = False
        self._set_scaling()
        self.stats: ScoreStats | None = None

    def copy(self) -> DynamicsModel:
        """A new task's starting point: same weights and scaling, empty replay, fresh optimiser."""
        twin = DynamicsModel(self.obs_dim, self.act_dim, self.score_dims, self.config, self.generator)
        twin.net.load_state_dict(self.net.state_dict())
        twin.x_mean, twin.x_sd, twin.y_mean, twin.y_sd = self.x_mean, self.x_sd, self.y_mean, self.y_sd
        twin.frozen = True
        return twin

    def checkpoint(self, rows: list[Rows]) -> Checkpoint:
        return Checkpoint(
            {k: v.clone() for k, v in self.net.state_dict().items()}, copy.copy(self.stats), rows
        )

    def restore(self, checkpoint: Checkpoint) -> None:
        self.net.load_state_dict(checkpoint.weights)
        self.stats = copy.copy(checkpoint.stats)

    def state_dict(self) -> dict:
        """Everything the model learnt and counted, for a run checkpoint."""
        return {
            "net": self.net.state_dict(),
            "optimizer": self.optimizer.state_dict(),
            "fit": self.fit.state_dict(),
            "held_out": self.held_out.state_dict(),
            "rows_added": self._rows_added,
            "train_credit": self._train_credit,
            "count": self._count,
            "sums": list(self._sums),
            "frozen": self.frozen,
            "scaling": [self.x_mean, self.x_sd, self.y_mean, self.y_sd],
            "stats": None if self.stats is None else self.stats.state_dict(),
        }

    def load_state_dict(self, state: dict) -> None:
        self.net.load_state_dict(state["net"])
        self.optimizer.load_state_dict(state["optimizer"])
        self.fit.load_state_dict(state["fit"])
        self.held_out.load_state_dict(state["held_out"])
        self._rows_added, self._train_credit = state["rows_added"], state["train_credit"]
        self._count, self._sums, self.frozen = state["count"], list(state["sums"]), state["frozen"]
        self.x_mean, self.x_sd, self.y_mean, self.y_sd = state["scaling"]
        self.stats = ScoreStats.from_state_dict(state["stats"])

    @property
    def channels(self) -> int:
        return len(self.score_dims) + self.config.score_mean

    # --- data -----------------------------------------------------------------------------

    def add(self, x: torch.Tensor, y: torch.Tensor) -> None:
        held = (self._rows_added + torch.arange(len(x))) % self.config.holdout_every == 0
        self._rows_added += len(x)
        self.fit.add(x[~held], y[~held])
        self.held_out.add(x[held], y[held])
        if not self.frozen:
            self._count += len(x)
            for total, values in zip(self._sums, (x, x.square(), y, y.square())):
                total += values.sum(0, dtype=torch.float64)
            self._set_scaling()

    def _set_scaling(self) -> None:
        def mean_sd(total: torch.Tensor, squares: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
            if self._count < 2:
                return torch.zeros(len(total)), torch.ones(len(total))
            mean = total / self._count
            var = (squares / self._count - mean.square()).clamp_min(0.0)
            # A floor keeps near-constant inputs (or targets) from being blown up.
            return mean.float(), var.sqrt().clamp_min(1e-3).float()

        self.x_mean, self.x_sd = mean_sd(self._sums[0], self._sums[1])
        self.y_mean, self.y_sd = mean_sd(self._sums[2], self._sums[3])

    def freeze_scaling(self) -> None:
        self.frozen = True

    # --- learning and scoring -------------------------------------------------------------

    def _forward(self, x: torch.Tensor, y: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Squared error (standardised units) and predicted log-variance, per dimension."""
        out = self.net((x - self.x_mean) / self.x_sd)
        mean, log_var = out[:, : self.obs_dim], out[:, self.obs_dim :].clamp(_LOG_VAR_MIN, _LOG_VAR_MAX)
        return ((y - self.y_mean) / self.y_sd - mean).square(), log_var

    def train(self, new_steps: int, every: int) -> None:
        """One gradient step per `every` env-steps seen (a credit, so batch sizes don't matter)."""
        self._train_credit += new_steps
        while self._train_credit >= every:
            self._train_credit -= every
            if self.held_out.size >= self.config.train_batch // self.config.holdout_every:
                self._gradient_step()

    def _gradient_step(self) -> None:
        n_fit = self.config.train_batch
        x_fit, y_fit = self.fit.sample(n_fit, self.generator)
        x_out, y_out = self.held_out.sample(max(1, n_fit // self.config.holdout_every), self.generator)
        sq_err, log_var = self._forward(torch.cat([x_fit, x_out]), torch.cat([y_fit, y_out]))
        # The mean head fits the target on `fit` rows; the variance head fits the detached
        # squared error on held-out rows (a Gaussian likelihood for the variance alone).
        out_err, out_log_var = sq_err[n_fit:].detach(), log_var[n_fit:]
        loss = sq_err[:n_fit].mean() + (out_log_var + out_err * torch.exp(-out_log_var)).mean()
        self.optimizer.zero_grad(set_to_none=True)
        loss.backward()
        self.optimizer.step()

    @torch.no_grad()
    def scores(self, x: torch.Tensor, y: torch.Tensor) -> np.ndarray:
        """(rows, channels): log(squared error / expected + floor) per scored dim, then the mean
        over all dims."""
        sq_err, log_var = self._forward(x, y)
        per_dim = torch.log(sq_err * torch.exp(-log_var) + self.config.error_floor).double()
        channels = [per_dim[:, self.score_dims]]
        if self.config.score_mean:
            channels.append(per_dim.mean(1, keepdim=True))
        return torch.cat(channels, dim=1).numpy()

    def misfit(self, window: list[Rows]) -> float:
        """How badly a window of batches fits: the largest channel mean of its standardised block scores."""
        assert self.stats is not None
        blocker = BlockScores(self.config.block_batches, self.config.env_trim)
        blocks = np.concatenate([blocker.add(self.scores(r.x, r.y), r.envs, r.num_envs) for r in window])
        return float(self.stats.z(blocks).mean(axis=0).max())


class DynamicsResidualDetector(ChangeDetector):
    """Fires when a learned dynamics model's error, judged against its own norm, shifts up."""

    method = "dynamics"

    def __init__(self, config: DynamicsDetectorConfig | None = None) -> None:
        super().__init__()
        self.config = config or DynamicsDetectorConfig()
        self.config.validate()
        self._generator = torch.Generator().manual_seed(self.config.seed)
        self._tracker = TransitionTracker()
        self._blocks = BlockScores(self.config.block_batches, self.config.env_trim)
        self._tests: list[Cusum] = []  # one per channel, made with the first model
        self._models: OrderedDict[str, DynamicsModel] = OrderedDict()  # least recently used first
        self.phase = WARMUP
        self._phase_steps = 0  # env-steps (transitions) in this phase
        self._calibration: list[np.ndarray] = []
        self._window: list[Rows] = []
        self._checkpoints: deque[Checkpoint] = deque(maxlen=2)  # of the current model, while testing
        self._recent: deque[Rows] = deque()  # the current task's last batches: a checkpoint keeps them
        self._since_checkpoint = 0
        self._fired_score = 0.0
        self.last_fit: dict[str, float] = {}  # the confirm window's misfit under each task model
        self.last_fit_before: dict[str, float] = {}  # the same for the batches before the change
        self._decisions: deque[AlarmDecision] = deque(maxlen=100)  # until `pop_decisions`

    @property
    def model(self) -> DynamicsModel | None:
        return self._models.get(self.task)

    def pop_decisions(self) -> list[AlarmDecision]:
        """The decisions taken since the last call (the last 100 at most), oldest first."""
        decisions = list(self._decisions)
        self._decisions.clear()
        return decisions

    @property
    def statistic(self) -> float:
        """The largest CUSUM statistic now (0 outside the test phase)."""
        return max((t.statistic for t in self._tests), default=0.0)

    # --- checkpoints ----------------------------------------------------------------------

    def state_dict(self) -> dict:
        """The whole detector as tensors and plain data (`torch.load(..., weights_only=True)`
        reads it back): fed the same batches after `load_state_dict`, a fresh detector takes
        the decisions this one would have taken."""
        tracker = self._tracker.state_dict()
        return {
            "tasks_seen": self._tasks_seen,
            "task": self.task,
            "generator": self._generator.get_state(),
            "tracker": {**tracker, "obs": None if tracker["obs"] is None else _tensor(tracker["obs"])},
            "blocks": self._blocks.state_dict(),
            "tests": [t.statistic for t in self._tests],
            "models": [
                {"label": label, "dims": [m.obs_dim, m.act_dim, list(m.score_dims)], **m.state_dict()}
                for label, m in self._models.items()
            ],
            "phase": self.phase,
            "phase_steps": self._phase_steps,
            "calibration": [_tensor(block) for block in self._calibration],
            "window": [r.state_dict() for r in self._window],
            "recent": [r.state_dict() for r in self._recent],
            "checkpoints": [
                {
                    "weights": c.weights,
                    "stats": None if c.stats is None else c.stats.state_dict(),
                    "rows": [r.state_dict() for r in c.rows],
                }
                for c in self._checkpoints
            ],
            "since_checkpoint": self._since_checkpoint,
            "fired_score": self._fired_score,
            "last_fit": dict(self.last_fit),
            "last_fit_before": dict(self.last_fit_before),
        }

    def load_state_dict(self, state: dict) -> None:
        """Put a freshly made detector (same config) where `state_dict` left one."""
        self._tasks_seen, self.task = state["tasks_seen"], state["task"]
        obs = state["tracker"]["obs"]
        self._tracker.load_state_dict({**state["tracker"], "obs": None if obs is None else obs.numpy()})
        self._blocks.load_state_dict(state["blocks"])
        self._tests = [Cusum(self.config.cusum_k, self.config.cusum_h) for _ in state["tests"]]
        for test, statistic in zip(self._tests, state["tests"]):
            test.statistic = statistic
        self._models = OrderedDict()
        for m in state["models"]:
            obs_dim, act_dim, dims = m["dims"]
            model = DynamicsModel(obs_dim, act_dim, list(dims), self.config, self._generator)
            model.load_state_dict(m)
            self._models[m["label"]] = model
        self.phase, self._phase_steps = state["phase"], state["phase_steps"]
        self._calibration = [block.numpy() for block in state["calibration"]]
        self._window = [Rows.from_state_dict(r) for r in state["window"]]
        # (a checkpoint of older code has no recent batches: its next decision sees none before)
        self._recent = deque(Rows.from_state_dict(r) for r in state.get("recent", []))
        self._checkpoints = deque(
            (
                Checkpoint(
                    c["weights"],
                    ScoreStats.from_state_dict(c["stats"]),
                    [Rows.from_state_dict(r) for r in c.get("rows", [])],
                )
                for c in state["checkpoints"]
            ),
            maxlen=self._checkpoints.maxlen,
        )
        self._since_checkpoint, self._fired_score = state["since_checkpoint"], state["fired_score"]
        self.last_fit = dict(state["last_fit"])
        self.last_fit_before = dict(state.get("last_fit_before", {}))
        self._generator.set_state(state["generator"])  # last: making the models drew from it

    # --- the stream -----------------------------------------------------------------------

    def observe(self, batch: StepBatch) -> list[TaskChange]:
        rows = self._rows(batch)
        if rows is None:
            return []
        if self.model is None:
            self._start(batch, rows)
        model = self.model
        if (model.obs_dim + model.act_dim, model.obs_dim) != (rows.x.shape[1], rows.y.shape[1]):
            return []  # another robot's stream: nothing this model can judge
        self._phase_steps += len(rows.x)
        if self.phase == WARMUP:
            self._warm_up(model, rows)
        elif self.phase == CALIBRATE:
            self._calibrate(model, rows)
        elif self.phase == TEST:
            self._watch(model, rows)
        else:
            return self._confirm(batch, rows)
        return []

    def _rows(self, batch: StepBatch) -> Rows | None:
        """The batch's transitions with finite values, or None when it has none to judge."""
        t = self._tracker.transitions(batch)
        if t is None or t.obs.ndim != 2 or t.action.ndim != 2:
            return None
        x = np.concatenate([t.obs, t.action], axis=1)
        y = t.next_obs - t.obs
        finite = np.isfinite(x).all(axis=1) & np.isfinite(y).all(axis=1)
        if not finite.any():
            return None
        return Rows(
            torch.from_numpy(x[finite].astype(np.float32)),
            torch.from_numpy(y[finite].astype(np.float32)),
            t.envs[finite],
            batch.num_envs,
        )

    def _start(self, batch: StepBatch, rows: Rows) -> None:
        obs_dim = rows.y.shape[1]
        names = list(batch.obs_names)
        if self.config.score_obs:  # (none of them in a stream without these names)
            dims = [names.index(n) for n in self.config.score_obs if n in names]
        else:
            dims = list(range(obs_dim))
        if not dims and not self.config.score_mean:
            dims = list(range(obs_dim))  # at least one channel
        model = DynamicsModel(obs_dim, rows.x.shape[1] - obs_dim, dims, self.config, self._generator)
        self._models[self.task] = model
        self._tests = [Cusum(self.config.cusum_k, self.config.cusum_h) for _ in range(model.channels)]

    def _enter(self, phase: str) -> None:
        self.phase, self._phase_steps = phase, 0
        self._blocks.clear()
        self._calibration, self._window = [], []
        self._checkpoints.clear()
        self._since_checkpoint = 0
        for test in self._tests:
            test.reset()

    # --- phases ---------------------------------------------------------------------------

    def _remember(self, rows: Rows) -> None:
        """Keep the current task's last confirm window's worth of batches (a block at least)."""
        self._recent.append(rows)
        while len(self._recent) > self.config.block_batches and (
            sum(len(r.x) for r in self._recent) - len(self._recent[0].x) >= self.config.confirm_steps
        ):
            self._recent.popleft()

    def _warm_up(self, model: DynamicsModel, rows: Rows) -> None:
        self._remember(rows)
        model.add(rows.x, rows.y)
        model.train(len(rows.x), self.config.warmup_train_every)
        if self._phase_steps >= self.config.warmup_steps:
            model.freeze_scaling()
            self._enter(CALIBRATE)

    def _calibrate(self, model: DynamicsModel, rows: Rows) -> None:
        # Scored before it is learnt from, as every transition is while testing.
        self._calibration.append(self._blocks.add(model.scores(rows.x, rows.y), rows.envs, rows.num_envs))
        self._remember(rows)
        model.add(rows.x, rows.y)
        model.train(len(rows.x), self.config.train_every)
        blocks = np.concatenate(self._calibration)
        if self._phase_steps >= self.config.calibration_steps and len(blocks) >= 2:
            model.stats = ScoreStats(blocks, self.config.stats_half_life)
            self._enter(TEST)

    def _watch(self, model: DynamicsModel, rows: Rows) -> None:
        assert model.stats is not None
        k, clip = self.config.cusum_k, self.config.z_clip
        steps = self._blocks.steps + len(rows.x)  # the block this batch may finish
        for block in self._blocks.add(model.scores(rows.x, rows.y), rows.envs, rows.num_envs):
            z = np.clip(model.stats.z(block), -clip, clip)
            model.stats.update(block, steps)
            fired = []
            for channel, (test, value) in enumerate(zip(self._tests, z.tolist())):
                before = test.statistic
                if test.update([value]) is not None:
                    fired.append((before + value - k, channel))
            if fired:
                self._fired_score = max(fired)[0]
                self.phase, self._phase_steps = CONFIRM, 0  # (keeps the checkpoints)
                self._blocks.clear()
                return
        model.add(rows.x, rows.y)
        model.train(len(rows.x), self.config.train_every)
        self._remember(rows)
        self._since_checkpoint += len(rows.x)
        if not self._checkpoints or self._since_checkpoint >= self.config.rollback_steps:
            self._checkpoints.append(model.checkpoint(list(self._recent)))
            self._since_checkpoint = 0

    def _confirm(self, batch: StepBatch, rows: Rows) -> list[TaskChange]:
        """Collect a window after the alarm, then decide: false alarm, a known task, or a new one."""
        self._window.append(rows)
        if self._phase_steps < self.config.confirm_steps or len(self._window) < self.config.block_batches:
            return []
        window = self._window
        # The model kept learning during the detection delay, perhaps on a new task already:
        # judge (and keep) it as it was before.
        before = []
        if self._checkpoints:
            self.model.restore(self._checkpoints[0])
            before = self._checkpoints[0].rows
        judged = {label: m for label, m in self._models.items() if m.stats is not None}
        self.last_fit = {label: m.misfit(window) for label, m in judged.items()}
        enough = len(before) >= self.config.block_batches
        self.last_fit_before = {label: m.misfit(before) for label, m in judged.items()} if enough else {}
        outcome, best = self.judge(self.task, self.last_fit, self.last_fit_before)
        alarmed_task = self.task
        if outcome == FALSE_ALARM:  # the current model still explains the data, and no other does
            change = None
            self._enter(TEST)
        elif outcome == KNOWN_TASK:  # the CUSUM's evidence says the current model stopped fitting
            change = self._change(batch, self._fired_score, self.config.cusum_h, to_task=best)
            self._enter(CALIBRATE)  # a known task: re-learn what its errors look like now
        else:
            closest = min(self.last_fit, key=self.last_fit.__getitem__)
            model = self._models[closest].copy()  # the closest body is the best starting point
            change = self._change(batch, self._fired_score, self.config.cusum_h)
            self._models[change.to_task] = model
            self._enter(WARMUP)
        self._decisions.append(
            AlarmDecision(
                batch.env_steps,
                batch.step_id,
                alarmed_task,
                self._fired_score,
                dict(self.last_fit),
                dict(self.last_fit_before),
                outcome,
                self.task,
            )
        )
        self._models.move_to_end(self.task)
        while len(self._models) > self.config.max_tasks:
            self._models.popitem(last=False)
        if change is not None:  # the window is the new task's first batches
            self._recent.clear()
        for r in window:
            self.model.add(r.x, r.y)
            self._remember(r)
        return [] if change is None else [change]

    def judge(
        self, task: str, misfits: dict[str, float], misfits_before: dict[str, float]
    ) -> tuple[str, str]:
        """The rule after an alarm, on the confirm window's misfit under each task model and
        the same models' misfit on the batches before (an alarm's evidence, as alarms.jsonl
        logs it; `task` the label when it fired): the outcome, and the known task that takes
        the window (`task` itself after a false alarm or for a new task)."""
        before = {label: misfits_before.get(label, -math.inf) for label in misfits}
        unchanged = self._unchanged(misfits[task], before[task])
        others = {label: fit for label, fit in misfits.items() if label != task}
        fitting = [
            label
            for label, fit in others.items()
            if self._takes(fit, before[label], misfits[task], unchanged)
        ]
        best = min(fitting, key=others.__getitem__, default=task)
        if best != task:
            return KNOWN_TASK, best
        return (FALSE_ALARM if unchanged else NEW_TASK), task

    def _unchanged(self, fit: float, fit_before: float) -> bool:
        """Whether the current task's model still explains the confirm window (misfit `fit`):
        it fits it (below veto_z), or fits it nearly as well as the batches before the alarm
        (within rise_z). The second is a model that drifted off its calibration while the
        policy learnt: its CUSUM fires on a body that did not change."""
        return fit < self.config.veto_z or fit - fit_before < self.config.rise_z

    def _takes(self, fit: float, fit_before: float, current_fit: float, current_unchanged: bool) -> bool:
        """Whether another known task's model takes the confirm window (misfit `fit`, and
        `fit_before` on the batches before): it must fit (below match_z), and fit better
        than the current task's model, or fit the window by drop_z better than the batches
        before the change. The second is a returning body whose model went stale while the
        policy moved on: the body just left (similar, its model fresh) can fit the window
        better, but the stale model fits the window far better than it fitted that body's
        batches, taken under the same policy, a moment before. With strict_takeover, while
        the current model still explains the window (`current_unchanged`), it takes both:
        either alone also comes from states that changed under one body (a new episode for
        every env at once)."""
        if not fit < self.config.match_z:
            return False
        fits_better = fit < current_fit
        dropped = fit_before - fit >= self.config.drop_z
        if self.config.strict_takeover and current_unchanged:
            return fits_better and dropped
        return fits_better or dropped
