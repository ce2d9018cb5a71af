"""The detector node's typed configuration (the `dpa_detector` section of config/detector.yaml).

Every detector's own configuration lives here too, so that reading or validating a
configuration (the `dpa` commands' parsers, the node's parameters) needs neither torch nor
scikit-learn: the detector modules import their class from here, never the other way.
Nested dataclasses become dotted parameter names: `dynamics.cusum_h`, `flip.confirm_steps`, ...
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

from dpa_msgs_py import contract
from dpa_msgs_py.params import check_period, from_assignments, load_params, option
from dpa_runtime import float_kernels

METHODS = ("dynamics", "reward", "state_gmm")
COVARIANCE_TYPES = ("full", "diag")


@dataclass
class DynamicsDetectorConfig:
    seed: int = option(0, "seeds the models' initial weights and the replay sampling")
    hidden_size: int = option(128, "units in each of the 2 hidden layers of the dynamics MLP")
    learning_rate: float = option(1e-3, "Adam's learning rate for the dynamics MLP")
    train_batch: int = option(512, "transitions per gradient step")
    buffer_size: int = option(100_000, "transitions of replay kept per task (oldest dropped first)")
    holdout_every: int = option(
        5,
        "every k-th transition is kept from the mean head and teaches the variance head "
        "the out-of-sample error",
    )
    warmup_steps: int = option(48_000, "env-steps a new task's model learns before it is calibrated")
    warmup_train_every: int = option(16, "env-steps per gradient step during warm-up")
    train_every: int = option(
        128, "env-steps per gradient step after warm-up (slow: absorbs drift, not a switch)"
    )
    rollback_steps: int = option(
        8_192,
        "a model leaving its task goes back to a checkpoint 1-2x this many env-steps "
        "old, from before the change it kept learning on until its test fired",
    )
    calibration_steps: int = option(
        16_384,
        "env-steps whose scores set the error statistics before testing "
        "(cover one episode of every env: the error varies along an episode)",
    )
    block_batches: int = option(8, "batches per block: the CUSUMs see one score per block and channel")
    env_trim: float = option(
        0.25, "share of envs dropped at each end (per channel) before averaging a block over envs"
    )
    score_obs: list[str] = option(
        ["v_rootx"], "observation names scored one by one, a channel each (empty: all)"
    )
    score_mean: bool = option(True, "one more channel: the mean score over all observation dimensions")
    error_floor: float = option(0.1, "added to the variance-normalised squared error before its log")
    stats_half_life: int = option(
        50_000, "env-steps over which the running mean/sd of block scores halve their memory"
    )
    cusum_k: float = option(1.0, "CUSUM allowance: half the shift (in block sd) it is tuned to")
    cusum_h: float = option(12.0, "CUSUM threshold (in block sd), the same for every channel")
    z_clip: float = option(
        5.0, "standardised block scores are clipped to +- this, so no single block decides"
    )
    confirm_steps: int = option(1_024, "env-steps scored under every known task model after a CUSUM fires")
    veto_z: float = option(
        1.0,
        "the alarm is dropped when the current task's model has a misfit below this on the "
        "confirm window and no other fits (misfit: the largest channel mean of its z scores)",
    )
    # Drift within a block raises the misfit less than a switch does; veto_z alone gave such
    # drift a new label. Picked on recorded streams: src/dpa_detector/README.md, "Drift".
    rise_z: float = option(
        2.0,
        "the alarm is also dropped when the current task's model misfits the confirm window by "
        "less than this more than the batches before the alarm, and no other model takes it "
        "(-.inf: never)",
    )
    # Loose enough for a returning body's stale model, tight enough for a new body; a body as
    # close to a known one as bigleg is to vanilla can pass it (src/dpa_detector/README.md).
    match_z: float = option(
        5.0, "another known task's model fits the confirm window when its misfit is below this"
    )
    # A returning body's stale model can fit worse than the fresh model of the body just left;
    # its large drop from the batches before the change says the window is its body.
    drop_z: float = option(
        3.0,
        "a known task's model below match_z also takes the confirm window when it misfits the "
        "batches before the change by this much more than the window (.inf: never)",
    )
    # New episodes' states alone can make a stale model drop by drop_z (E's seed 3). Off by
    # default: E2's runs, its test, decide nothing otherwise (src/dpa_detector/README.md).
    strict_takeover: bool = option(
        False,
        "true: while the current model still explains the confirm window, another takes it only "
        "if it fits it better AND by drop_z better than the batches before (false: either is "
        "enough, the rule of experiment E's runs)",
    )
    max_tasks: int = option(8, "task models kept; beyond that the least recently used is forgotten")

    def validate(self) -> None:
        for name in (
            "hidden_size",
            "learning_rate",
            "train_batch",
            "buffer_size",
            "holdout_every",
            "warmup_steps",
            "warmup_train_every",
            "train_every",
            "rollback_steps",
            "calibration_steps",
            "block_batches",
            "error_floor",
            "stats_half_life",
            "cusum_h",
            "z_clip",
            "confirm_steps",
            "veto_z",
            "match_z",
            "drop_z",
            "max_tasks",
        ):
            value = getattr(self, name)
            if not value > 0:  # also refuses NaN
                raise ValueError(f"dynamics detector: {name} must be > 0, got {value!r}")
        for name in ("learning_rate", "error_floor", "cusum_k", "cusum_h", "z_clip", "veto_z", "match_z"):
            if not math.isfinite(getattr(self, name)):
                raise ValueError(f"dynamics detector: {name} must be finite, got {getattr(self, name)!r}")
        if math.isnan(self.rise_z):
            raise ValueError("dynamics detector: rise_z must be a number (-.inf: never), got nan")
        if not self.cusum_k >= 0:
            raise ValueError(f"dynamics detector: cusum_k must be >= 0, got {self.cusum_k!r}")
        if self.holdout_every < 2:
            raise ValueError(
                f"dynamics detector: holdout_every must be >= 2 (1 would hold out everything), "
                f"got {self.holdout_every}"
            )
        if self.buffer_size < self.train_batch:
            raise ValueError(
                f"dynamics detector: buffer_size ({self.buffer_size}) must hold at least one "
                f"train_batch ({self.train_batch})"
            )
        if not 0.0 <= self.env_trim < 0.5:
            raise ValueError(f"dynamics detector: env_trim must be in [0, 0.5), got {self.env_trim!r}")
        if self.max_tasks < 2:
            raise ValueError(
                f"dynamics detector: max_tasks must be >= 2 to tell tasks apart, got {self.max_tasks}"
            )
        if not all(isinstance(n, str) and n for n in self.score_obs):
            raise ValueError(
                f"dynamics detector: score_obs must be observation names, got {self.score_obs!r}"
            )


@dataclass
class RewardDetectorConfig:
    min_episode_steps: int = option(
        1000,
        "a truncated episode shorter than this is not judged (cut short: a reset "
        "or a switch); terminated episodes always are",
    )
    reference_episodes: int = option(
        32, "the last N judged returns give the level and spread a decline is judged by"
    )
    min_reference: int = option(
        32, "returns needed in the reference before the test runs (at the start, after a detection)"
    )
    min_relative_spread: float = option(
        0.01,
        "the spread used is at least this fraction of |reference mean| "
        "(a very steady policy must not fire on a 1% dip)",
    )
    cusum_k: float = option(1.0, "CUSUM slack, in reference sds: half the decline it is tuned to catch")
    cusum_h: float = option(24.0, "CUSUM threshold, in reference sds of accumulated decline")

    def validate(self) -> None:
        if self.min_episode_steps < 1:
            raise ValueError(f"min_episode_steps must be >= 1, got {self.min_episode_steps}")
        if not 2 <= self.min_reference <= self.reference_episodes:
            raise ValueError(
                f"need 2 <= min_reference <= reference_episodes, got {self.min_reference} "
                f"and {self.reference_episodes}"
            )
        if self.min_relative_spread < 0:
            raise ValueError(f"min_relative_spread must be >= 0, got {self.min_relative_spread}")
        if self.cusum_k < 0 or self.cusum_h <= 0:
            raise ValueError(f"need cusum_k >= 0 and cusum_h > 0, got {self.cusum_k} and {self.cusum_h}")


@dataclass
class StateGmmConfig:
    warmup_steps: int = option(
        32_768, "env-steps of a new task's states gathered before its GMM is fitted (blind meanwhile)"
    )
    holdout_fraction: float = option(
        0.25, "the last part of the warm-up, kept out of the fit to calibrate the thresholds"
    )
    max_fit_states: int = option(
        8192, "states the GMM is fitted on at most (evenly thinned; bounds the fit's time)"
    )
    n_components: int = option(8, "Gaussian components of each task's mixture")
    covariance_type: str = option(
        "full", f"covariance of each component: one of {', '.join(COVARIANCE_TYPES)}"
    )
    reg_covar: float = option(1e-3, "added to the covariances' diagonals (states are standardised first)")
    state_quantile: float = option(
        0.99, "a state is OOD when its -log-likelihood passes this quantile of the held-out ones"
    )
    window_steps: int = option(4096, "env-steps of states the OOD rate is taken over")
    rate_margin: float = option(1.5, "alarm when the OOD rate passes this x the highest held-out window rate")
    probe_steps: int = option(1024, "env-steps of states gathered after an alarm to decide which task it is")
    seed: int = option(0, "seeds the GMM fits")

    def validate(self) -> None:
        if self.warmup_steps < 2 or self.window_steps < 1 or self.probe_steps < 1 or self.max_fit_states < 2:
            raise ValueError(
                "warmup_steps and max_fit_states must be >= 2, window_steps and probe_steps >= 1"
            )
        if not 0.0 < self.holdout_fraction < 1.0 or not 0.0 < self.state_quantile < 1.0:
            raise ValueError(
                f"holdout_fraction and state_quantile must be in (0, 1), got "
                f"{self.holdout_fraction} and {self.state_quantile}"
            )
        if self.n_components < 1 or self.reg_covar <= 0 or self.rate_margin <= 0:
            raise ValueError("n_components must be >= 1, reg_covar and rate_margin > 0")
        if self.covariance_type not in COVARIANCE_TYPES:
            raise ValueError(
                f"covariance_type must be one of {COVARIANCE_TYPES}, got {self.covariance_type!r}"
            )


@dataclass
class FlipDetectorConfig:
    flip_angle: float = option(
        math.pi / 2, "rad: |the torso's angle from upright| past this counts as flipped (pi/2: upside down)"
    )
    use_contact: bool = option(
        True, "the sim's fall flag also counts (HalfCheetah: head or torso on the floor; dpa_sim.robots)"
    )
    confirm_steps: int = option(10, "steps in a row the criterion must hold before a flip is reported")
    recover_steps: int = option(5, "steps in a row the criterion must be false before a recovery is reported")

    def validate(self) -> None:
        if not 0.0 < self.flip_angle < math.pi:
            raise ValueError(f"flip_angle must be in (0, pi) rad, got {self.flip_angle}")
        if self.confirm_steps < 1 or self.recover_steps < 1:
            raise ValueError(
                f"confirm_steps and recover_steps must be >= 1, got "
                f"{self.confirm_steps} and {self.recover_steps}"
            )


@dataclass
class DetectorConfig:
    methods: list[str] = option(
        list(METHODS), f"task-change detectors to run side by side: any of {', '.join(METHODS)}"
    )
    torch_threads: int = option(
        1, "torch threads of the dynamics model (1: no contention with the sim's core, reproducible)"
    )
    float_kernels: str = option(float_kernels.FROM_ENVIRONMENT, float_kernels.NODE_HELP)
    step_queue_depth: int = option(
        1000, "step batches the subscription may queue while the detectors catch up"
    )
    diagnostics_period_s: float = option(1.0, "period of the /diagnostics status (s)")
    checkpoint_file: str = option(
        "",
        "the detectors' state is saved here every checkpoint_every_s and at a clean stop, and "
        "loaded at start when it exists: a restarted node goes on where it was ('' = none)",
    )
    checkpoint_every_s: float = option(60.0, "seconds between two checkpoints (with checkpoint_file)")
    dynamics: DynamicsDetectorConfig = option(
        DynamicsDetectorConfig(), "ours: a learned model of s' from (s, a)"
    )
    reward: RewardDetectorConfig = option(
        RewardDetectorConfig(), "the seed paper's: a decline of episode returns"
    )
    state_gmm: StateGmmConfig = option(
        StateGmmConfig(), "the seed paper's: a GMM of the states, Mahalanobis distance"
    )
    flip: FlipDetectorConfig = option(
        FlipDetectorConfig(), "head or torso on the floor, or pitch past an angle"
    )

    def validate(self) -> None:
        unknown = [m for m in self.methods if m not in METHODS]
        if unknown or len(set(self.methods)) != len(self.methods):
            raise ValueError(f"methods must be distinct names from {METHODS}, got {self.methods}")
        if self.step_queue_depth < 1 or self.torch_threads < 1:
            raise ValueError("step_queue_depth and torch_threads must be >= 1")
        check_period("diagnostics_period_s", self.diagnostics_period_s)
        check_period("checkpoint_every_s", self.checkpoint_every_s)
        float_kernels.check_node_mode(self.float_kernels)
        for method in self.methods:
            getattr(self, method).validate()
        self.flip.validate()


def load_detector_config(path: str | Path | None) -> DetectorConfig:
    """The `dpa_detector` section of a parameter or run file (the defaults where it has none),
    validated. Raises ConfigError or ValueError with the reason."""
    config = load_params(DetectorConfig, path, contract.DETECTOR_NODE.name)
    config.validate()
    return config


def dynamics_options(
    assignments: list[str], base: DynamicsDetectorConfig | None = None
) -> DynamicsDetectorConfig:
    """The dynamics detector's options from command-line `NAME=VALUE` items (`rise_z=-.inf`)
    over `base` (or the defaults), validated: what the probe scripts' `--set` takes.
    Raises ConfigError or ValueError with the reason."""
    config = from_assignments(DynamicsDetectorConfig, assignments, base=base)
    config.validate()
    return config
