"""The seed paper's second task-change detector: states that a GMM of the current task finds unlikely.

For each task it meets, the detector
1. warms up: gathers the states s' of the first `warmup_steps` env-steps;
2. fits a Gaussian mixture (scikit-learn, on standardised states) to the first part of them
   and calibrates on the last part (`holdout_fraction`, later in time, so drift counts):
   a state is *out of distribution* (OOD) when its negative log-likelihood passes the
   `state_quantile` of the held-out states', and the OOD rate that raises an alarm is
   `rate_margin` x the highest rate seen over any window of the held-out states;
3. watches: the OOD rate over the last `window_steps` states; when it passes that
   threshold it probes `probe_steps` more states and asks every GMM it knows which one
   fits them (OOD rate at most that GMM's own threshold, the best-fitting by ratio):
   the current one (a passing disturbance: nothing is reported), another known task (a
   return to it: its label and GMM are reused), or none (a new task: report it and warm up).

The negative log-likelihood under the mixture is, per component, half the squared
Mahalanobis distance plus that component's log-determinant and weight: the paper's
Mahalanobis score made to weigh all components at once.

Cost: the fit (~1 s) happens once per new task, at the end of its warm-up; scoring a batch
is a few small NumPy products, ~0.1 ms for 16 states (the log-likelihood is computed here
from the fitted parameters, which skips scikit-learn's per-call checks). The probe delays
every report by `probe_steps` env-steps; that delay is part of the measured one.

The defaults were picked by a sweep on tuning streams (seed 100, `dpa detect-eval`'s random
and anchor-policy streams) over n_components {4, 8, 16} x state_quantile {0.9, 0.95, 0.99}
x rate_margin {1.25, 1.5, 2, 3} x window_steps {1024, 4096}: the highest recall with at
most 2 false alarms per 1M env-steps, then the shortest median delay.
What the states can tell is limited: under random actions the two bodies' state
distributions overlap almost entirely, and under a policy the vanilla states lie inside
BigLeg's, so a switch *to* vanilla is seen mostly through the first steps of the new
episodes (every env restarts at a switch, and a body falls differently from the initial pose).
"""

from __future__ import annotations

from collections import deque
from typing import TYPE_CHECKING

import numpy as np
from threadpoolctl import threadpool_limits

from dpa_detector.change_detector import ChangeDetector, TransitionTracker
from dpa_detector.config import StateGmmConfig
from dpa_msgs_py.records import StepBatch, TaskChange

if TYPE_CHECKING:
    from sklearn.mixture import GaussianMixture

WARMUP, WATCH, PROBE = "warmup", "watch", "probe"


class TaskModel:
    """One task's GMM with its calibrated thresholds."""

    def __init__(self, label: str, states: np.ndarray, config: StateGmmConfig) -> None:
        self.label = label
        n_fit = int(round(len(states) * (1.0 - config.holdout_fraction)))
        fit, held_out = states[:n_fit], states[n_fit:]
        self.mean = fit.mean(axis=0)
        self.scale = fit.std(axis=0) + 1e-6
        every = max(1, len(fit) // config.max_fit_states)
        # Imported here: scikit-learn adds seconds of CPU to a process's start, which every
        # process that holds a detection session would pay whether or not it runs this method.
        from sklearn.mixture import GaussianMixture

        gmm = GaussianMixture(
            config.n_components,
            covariance_type=config.covariance_type,
            reg_covar=config.reg_covar,
            random_state=config.seed,
        )
        # One BLAS thread: on a busy machine, threads that wait for cores make the fit ~10x slower.
        with threadpool_limits(1):
            gmm.fit(self._standardise(fit[::every]))
        self._set_parameters(gmm, config.covariance_type)

        # Calibration: per-state threshold, then the rate over windows of held-out states.
        nll = self.nll(held_out)
        self.state_threshold = float(np.quantile(nll, config.state_quantile))
        ood = (nll > self.state_threshold).astype(np.float64)
        window = min(config.window_steps, len(ood))
        sums = np.convolve(ood, np.ones(window), mode="valid")
        self.held_out_rate = float(sums.max() / window)
        self.rate_threshold = config.rate_margin * max(self.held_out_rate, 1.0 - config.state_quantile)

    def _standardise(self, states: np.ndarray) -> np.ndarray:
        return (states - self.mean) / self.scale

    def _set_parameters(self, gmm: GaussianMixture, covariance_type: str) -> None:
        self.means = gmm.means_  # (K, d)
        chol = gmm.precisions_cholesky_  # full: (K, d, d); diag: (K, d)
        if covariance_type == "diag":
            chol = np.stack([np.diag(c) for c in chol])
        self.precision_chol = chol
        # Per component: log weight + log det of the precision's Cholesky factor - d/2 log(2 pi).
        d = self.means.shape[1]
        log_det = np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(axis=1)
        self.log_norm = np.log(gmm.weights_) + log_det - 0.5 * d * np.log(2 * np.pi)
        self._mean_proj = np.einsum("kd,kde->ke", self.means, chol)

    def nll(self, states: np.ndarray) -> np.ndarray:
        """-log p(s) of each state (n, d) under the mixture."""
        x = self._standardise(states)
        y = np.einsum("nd,kde->nke", x, self.precision_chol) - self._mean_proj  # whitened, per component
        log_p = self.log_norm - 0.5 * np.einsum("nke,nke->nk", y, y)
        top = log_p.max(axis=1, keepdims=True)
        return -(top[:, 0] + np.log(np.exp(log_p - top).sum(axis=1)))

    def ood_rate(self, states: np.ndarray) -> float:
        return float(np.mean(self.nll(states) > self.state_threshold))


class StateGmmDetector(ChangeDetector):
    method = "state_gmm"

    def __init__(self, config: StateGmmConfig | None = None) -> None:
        super().__init__()
        self.config = config or StateGmmConfig()
        self.config.validate()
        self.tracker = TransitionTracker()
        self.models: dict[str, TaskModel] = {}  # every task it has fitted, by label
        self.phase = WARMUP
        self._gathered: list[np.ndarray] = []  # warm-up or probe states, batch by batch
        self._gathered_steps = 0
        self._window: deque[tuple[int, int]] = deque()  # (OOD states, states) per batch
        self._window_ood = self._window_states = 0
        self.alarm_rate = 0.0  # the OOD rate that raised the last alarm

    @property
    def rate(self) -> float:
        """The current OOD rate over the window (0 before the window has filled)."""
        return self._window_ood / self._window_states if self._window_states else 0.0

    def observe(self, batch: StepBatch) -> list[TaskChange]:
        t = self.tracker.transitions(batch)
        if t is None:
            return []
        states = t.next_obs
        if self.phase == WARMUP:
            self._gather(states)
            if self._gathered_steps >= self.config.warmup_steps:
                self._fit()
            return []
        if self.phase == PROBE:
            self._gather(states)
            return self._decide(batch) if self._gathered_steps >= self.config.probe_steps else []
        model = self.models[self.task]
        self._slide(int(np.sum(model.nll(states) > model.state_threshold)), len(states))
        if self._window_states >= self.config.window_steps and self.rate > model.rate_threshold:
            self.alarm_rate = self.rate
            self._start(PROBE)
        return []

    # --- phases -----------------------------------------------------------------------------

    def _start(self, phase: str, keep_gathered: bool = False) -> None:
        self.phase = phase
        if not keep_gathered:
            self._gathered, self._gathered_steps = [], 0
        self._window.clear()
        self._window_ood = self._window_states = 0

    def _gather(self, states: np.ndarray) -> None:
        self._gathered.append(states.copy())
        self._gathered_steps += len(states)

    def _slide(self, ood: int, n: int) -> None:
        self._window.append((ood, n))
        self._window_ood += ood
        self._window_states += n
        # Drop whole batches while the rest still fills the window.
        while self._window_states - self._window[0][1] >= self.config.window_steps:
            old_ood, old_n = self._window.popleft()
            self._window_ood -= old_ood
            self._window_states -= old_n

    def _fit(self) -> None:
        states = np.concatenate(self._gathered)
        self.models[self.task] = TaskModel(self.task, states, self.config)
        self._start(WATCH)

    def _decide(self, batch: StepBatch) -> list[TaskChange]:
        """After an alarm: which known GMM fits the probe states, if any?"""
        probe = np.concatenate(self._gathered)
        fits = {label: m.ood_rate(probe) / m.rate_threshold for label, m in self.models.items()}
        best = min(fits, key=fits.get)
        current = self.models[self.task]
        score, threshold = self.alarm_rate, current.rate_threshold
        if fits[best] <= 1.0 and best == self.task:
            self._start(WATCH)  # the current task's GMM still fits: a passing disturbance
            return []
        if fits[best] <= 1.0:
            change = self._change(batch, score, threshold, to_task=best)
            self._start(WATCH)
            return [change]
        change = self._change(batch, score, threshold)  # a new label
        self._start(WARMUP, keep_gathered=True)  # the probe states begin its warm-up
        return [change]
