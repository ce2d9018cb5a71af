"""The learner's typed configuration (the `dpa_learner` section of a ROS parameter file).

Nested dataclasses become dotted parameter names: `ppo.learning_rate`, `anchor.tau`, ...
"""

from __future__ import annotations

from dataclasses import dataclass

from dpa_learner import update_backend
from dpa_msgs_py import contract
from dpa_msgs_py.params import option
from dpa_runtime import float_kernels

ANCHOR_SCHEDULES = ("constant", "linear", "exponential", "step", "kl_target")
ANCHOR_COMBINES = ("last", "sum")
TASK_SOURCES = ("oracle", "detector")


@dataclass
class PPOConfig:
    """PPO's hyperparameters; the defaults follow CleanRL's ppo_continuous_action.py."""

    seed: int = option(0, "seeds the network's initial weights and the minibatch shuffles")
    num_steps: int = option(128, "rollout length per env before each update (16 envs x 128 = 2048)")
    gamma: float = option(0.99, "discount factor")
    gae_lambda: float = option(0.95, "GAE's lambda (bias / variance trade-off of the advantages)")
    learning_rate: float = option(3e-4, "Adam's learning rate")
    anneal_lr: bool = option(False, "decay the learning rate linearly to 0 over the run")
    update_epochs: int = option(10, "passes over the rollout per update")
    num_minibatches: int = option(32, "minibatches per pass over the rollout")
    norm_adv: bool = option(True, "normalise the advantages within each minibatch")
    clip_coef: float = option(0.2, "PPO's ratio clipping range")
    clip_value_loss: bool = option(True, "clip the value change per update like the ratio")
    ent_coef: float = option(0.0, "entropy bonus coefficient c_e")
    vf_coef: float = option(0.5, "value loss coefficient c_v")
    max_grad_norm: float = option(0.5, "global gradient-norm clipping")
    hidden_size: int = option(64, "units per hidden layer of the actor and of the critic")
    hidden_layers: int = option(2, "hidden layers of the actor and of the critic (tanh)")
    init_log_std: float = option(0.0, "initial log standard deviation of the actions")
    obs_clip: float = option(10.0, "normalised observations are clipped to +- this")
    reward_scaling: bool = option(True, "divide rewards by the running std of the discounted return")
    reward_clip: float = option(10.0, "scaled rewards are clipped to +- this")
    update_backend: str = option(
        update_backend.DEFAULT,
        "how each minibatch's gradient step runs: 'eager' (op by op, what every run before this "
        "option ran) or 'compiled' (one torch.compile graph, faster: `dpa bench update`; needs a "
        "C++ compiler: eager without one); each gives its own last bits",
        before=update_backend.BEFORE_THE_OPTION,
    )

    def validate(self) -> None:
        if self.num_steps < 1 or self.update_epochs < 1 or self.num_minibatches < 1:
            raise ValueError("num_steps, update_epochs and num_minibatches must be >= 1")
        if self.hidden_size < 1 or self.hidden_layers < 1:
            raise ValueError("hidden_size and hidden_layers must be >= 1")
        if not 0.0 <= self.gamma <= 1.0 or not 0.0 <= self.gae_lambda <= 1.0:
            raise ValueError("gamma and gae_lambda must be in [0, 1]")
        update_backend.check(self.update_backend)
        if self.learning_rate <= 0 or self.clip_coef <= 0 or self.max_grad_norm <= 0 or self.obs_clip <= 0:
            raise ValueError("learning_rate, clip_coef, max_grad_norm and obs_clip must be > 0")


@dataclass
class AnchorConfig:
    """The DPA penalty lambda(t) * KL(pi_anchor || pi_theta) and where anchors come from."""

    lam: float = option(1.0, "lambda0: the penalty's weight right after a task switch")
    schedule: str = option("constant", f"lambda(t) after a switch: one of {', '.join(ANCHOR_SCHEDULES)}")
    horizon: int = option(1_000_000, "env-steps: 'linear' reaches 0 here, 'step' drops to 0 here")
    half_life: float = option(250_000.0, "env-steps for 'exponential' to halve lambda")
    kl_target: float = option(0.1, "'kl_target': the KL(anchor || policy) budget lambda is adapted to hold")
    kl_step: float = option(
        1.0, "'kl_target': dual-ascent step, lambda change per unit of KL excess per update"
    )
    combine: str = option("last", "'last': penalise the newest anchor only; 'sum': all anchors summed")
    tasks: list[str] = option(["vanilla", "bigleg"], "tasks with a good-policy threshold (parallel to tau)")
    tau: list[float] = option([1000.0, 1000.0], "threshold tau_i on the mean episode return, one per task")
    default_tau: float = option(
        1000.0, "threshold of tasks not in `tasks`, e.g. a detector's labels task_0, task_1, ..."
    )
    good_window: int = option(10, "K: the mean return is taken over the last K episodes of a task")
    store_dir: str = option("anchors", "folder of the persistent anchor store")
    max_per_task: int = option(5, "anchors kept per task (the worst score is dropped)")

    def validate(self) -> None:
        if self.lam < 0:
            raise ValueError(f"lam must be >= 0, got {self.lam}")
        if self.schedule not in ANCHOR_SCHEDULES:
            raise ValueError(f"schedule must be one of {ANCHOR_SCHEDULES}, got {self.schedule!r}")
        if self.combine not in ANCHOR_COMBINES:
            raise ValueError(f"combine must be one of {ANCHOR_COMBINES}, got {self.combine!r}")
        if len(self.tasks) != len(self.tau):
            raise ValueError(f"tasks ({len(self.tasks)}) and tau ({len(self.tau)}) must have the same length")
        if len(set(self.tasks)) != len(self.tasks):
            raise ValueError(f"tasks must not repeat, got {self.tasks}")
        if self.horizon < 1 or self.half_life <= 0:
            raise ValueError("horizon must be >= 1 and half_life > 0")
        if self.kl_target <= 0 or self.kl_step <= 0:
            raise ValueError(f"kl_target and kl_step must be > 0, got {self.kl_target}, {self.kl_step}")
        if self.good_window < 1 or self.max_per_task < 1:
            raise ValueError("good_window and max_per_task must be >= 1")

    def thresholds(self) -> dict[str, float]:
        return dict(zip(self.tasks, self.tau))

    def threshold(self, task: str) -> float:
        return self.thresholds().get(task, self.default_tau)


@dataclass
class FlipWarmStart:
    """The seed paper's fourth flip counter-measure: go back to the last policy before a flip."""

    enabled: bool = option(False, "on a rollout that flips too often, restore the last pre-flip policy")
    rate_limit: float = option(
        0.5, "share of env-steps with head or torso on the floor that counts as flipping"
    )

    def validate(self) -> None:
        if not 0.0 < self.rate_limit <= 1.0:
            raise ValueError(f"warm_start.rate_limit must be in (0, 1], got {self.rate_limit}")


@dataclass
class ConsolidationConfig:
    """Policy Consolidation (Kaplanis et al. 2019), a baseline that needs no task boundaries:
    the acting policy is the first of a cascade of policies, each held near its neighbours'
    previous selves, the deeper ones by ever larger weights and ever smaller steps, so that
    they remember the policy over ever longer times. The defaults are the authors' published
    settings (their code's run_single.py: 8 policies, omega 4, omega_12 1, beta 0.5)."""

    enabled: bool = option(
        False, "train a cascade of hidden policies beside the acting one, with the KL-penalised PPO loss"
    )
    depth: int = option(8, "policies in the cascade, the acting one included")
    omega: float = option(
        4.0,
        "omega: the weight of each hidden policy's KL to the one before it; also the ratio "
        "by which beta grows and the learning rate shrinks from one policy to the next",
    )
    omega_12: float = option(1.0, "omega_1,2: the weight of the acting policy's KL to the first hidden one")
    beta: float = option(0.5, "beta: the acting policy's KL(new || old) weight (PPO with a fixed KL penalty)")

    def validate(self) -> None:
        if self.depth < 2:
            raise ValueError(
                f"consolidation.depth must be >= 2 (an acting and a hidden policy), got {self.depth}"
            )
        if self.omega <= 0 or self.omega_12 < 0 or self.beta < 0:
            raise ValueError(
                f"consolidation: omega must be > 0, omega_12 and beta >= 0, got "
                f"{self.omega}, {self.omega_12}, {self.beta}"
            )


@dataclass
class EWCConfig:
    """Online Elastic Weight Consolidation (Kirkpatrick et al. 2017; Schwarz et al. 2018), a
    baseline of the continual-learning field: at each task change, the diagonal Fisher
    information of the policy at the task's last rollout is added to a decayed running sum, the
    weights become the new centre, and every later update pays lam/2 * sum F (theta - theta*)^2."""

    enabled: bool = option(False, "add the online-EWC penalty (setting name ewc)")
    lam: float = option(1000.0, "the penalty's weight lambda_EWC")
    decay: float = option(1.0, "gamma: the running Fisher's decay at each task change (1: plain sum)")
    value: bool = option(False, "penalise the critic's weights too (its Fisher: of a unit-variance Gaussian)")

    def validate(self) -> None:
        if self.lam < 0 or not 0.0 <= self.decay <= 1.0:
            raise ValueError(f"ewc: lam must be >= 0 and decay in [0, 1], got {self.lam}, {self.decay}")


@dataclass
class BCReplayConfig:
    """Behaviour-cloning replay (after CLEAR, Rolnick et al. 2019, for an on-policy learner): a
    reservoir of states from the run's rollouts, each labelled with its task, and at every update
    lam * KL(pi_anchor(.|s) || pi_theta(.|s)) at stored states s of each anchor's own task,
    where DPA's anchor penalty takes the KL at the current task's states."""

    enabled: bool = option(False, "add the replayed-states KL to the anchors (setting name bc-replay)")
    lam: float = option(1.0, "the replay penalty's weight")
    buffer_size: int = option(50_000, "states kept (reservoir sampling over every state trained on)")

    def validate(self) -> None:
        if self.lam < 0 or self.buffer_size < 1:
            raise ValueError(
                f"bc_replay: lam must be >= 0, buffer_size >= 1, got {self.lam}, {self.buffer_size}"
            )


@dataclass
class LearnerConfig:
    total_env_steps: int = option(
        20_000_000, "length of the run (with ppo.anneal_lr the learning rate anneals over it)"
    )
    torch_threads: int = option(1, "torch intra-op threads (1: fastest for 2x64 nets, and bit-reproducible)")
    float_kernels: str = option(
        "native",
        "torch's floating-point kernels: 'native' (the CPU's own, fastest; a seed repeats its numbers "
        "on the same kind of CPU) or 'portable' (the same on every x86-64 CPU; dpa_runtime.float_kernels)",
    )
    task_source: str = option(
        "oracle",
        "'oracle': the sim's ground-truth task in each batch; "
        "'detector': the labels of the detector's /dpa/task_change events (unsupervised)",
    )
    detector_method: str = option("dynamics", "with task_source 'detector': whose events to follow")
    task_input: bool = option(
        False,
        "the policy also sees the task: a one-hot over anchor.tasks beside the state (task-incremental "
        "learning; oracle labels only, as the evaluator must know each body's slot)",
    )
    eval_every: int = option(
        50_000,
        "publish the policy for evaluation every K env-steps of training, and at the end (0: never); "
        "with an evaluator, anchor candidates are scored by their own evaluation",
    )
    eval_wait_s: float = option(
        120.0, "at a task switch, wait this long at most for the candidates' evaluations to come back"
    )
    checkpoint_every_s: float = option(
        60.0,
        "in-process runs (dpa train): seconds between checkpoints for --resume (learner_node: every update)",
    )
    out_dir: str = option("runs/learner", "learner_node: metrics.jsonl, the anchor store and the checkpoint")
    # Set by a launcher that starts an evaluator: without the wait, the first policies would be
    # scored by their training return, as if no evaluator ran.
    wait_for_evaluator: bool = option(
        False,
        f"learner_node: hold the first step batch until an evaluator listens on {contract.POLICY.name} "
        "(at most eval_wait_s); the launchers set it when they start one",
    )
    ppo: PPOConfig = option(PPOConfig(), "PPO hyperparameters")
    anchor: AnchorConfig = option(AnchorConfig(), "the anchor penalty and the anchor store")
    warm_start: FlipWarmStart = option(FlipWarmStart(), "warm start from before a flip")
    consolidation: ConsolidationConfig = option(
        ConsolidationConfig(), "Policy Consolidation, the baseline that anchors without task changes"
    )
    ewc: EWCConfig = option(EWCConfig(), "online EWC, the field's weight-space baseline")
    bc_replay: BCReplayConfig = option(BCReplayConfig(), "behaviour-cloning replay of stored states")

    @property
    def policy_tasks(self) -> tuple[str, ...]:
        """The tasks the policy sees as input (anchor.tasks with task_input, else none)."""
        return tuple(self.anchor.tasks) if self.task_input else ()

    def validate(self) -> None:
        if self.total_env_steps < 1:
            raise ValueError(f"total_env_steps must be >= 1, got {self.total_env_steps}")
        if self.checkpoint_every_s < 0:
            raise ValueError(f"checkpoint_every_s must be >= 0, got {self.checkpoint_every_s}")
        if self.eval_every < 0 or self.eval_wait_s < 0:
            raise ValueError(
                f"eval_every and eval_wait_s must be >= 0, got {self.eval_every}, {self.eval_wait_s}"
            )
        if self.float_kernels not in float_kernels.MODES:
            raise ValueError(
                f"float_kernels must be one of {float_kernels.MODES}, got {self.float_kernels!r}"
            )
        if self.task_source not in TASK_SOURCES:
            raise ValueError(f"task_source must be one of {TASK_SOURCES}, got {self.task_source!r}")
        if self.task_input and self.task_source != "oracle":
            raise ValueError(
                "task_input needs task_source 'oracle': a detector's labels (task_0, ...) name no body, "
                "so the evaluator could not tell the policy which task it runs"
            )
        self.ppo.validate()
        self.anchor.validate()
        self.warm_start.validate()
        self.consolidation.validate()
        self.ewc.validate()
        self.bc_replay.validate()
