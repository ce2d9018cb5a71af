# Experiment T (docs/results): the weights of the field's baselines for experiments A and B2,
# chosen here on a seed that no reported run uses (101), before any A or B2 run of them.
# B2's protocol cut to its first two blocks (vanilla 1M env-steps, then backward 1M, the task
# in the policy's input): the pair that conflicts, where a weight shows. Three weights a
# method, a decade apart; the rule, fixed before the runs: the weight whose final policy has
# the highest mean of its two tasks' evaluated returns (B2's average performance after the
# second block) is the one A and B2 run with. Eager update, as A's and B2's archived runs.
#   dpa sweep --config config/experiments/t_baseline_weights.yaml --out /work/runs/T --serial
dpa_sweep:
  ros__parameters:
    seeds: [101]
    lambdas: []
    kl_targets: []
    variants:
      - "ewc-100: {dpa_learner: {ewc: {enabled: true, lam: 100.0}}}"
      - "ewc-1000: {dpa_learner: {ewc: {enabled: true, lam: 1000.0}}}"
      - "ewc-10000: {dpa_learner: {ewc: {enabled: true, lam: 10000.0}}}"
      - "bc-replay-0.1: {dpa_learner: {bc_replay: {enabled: true, lam: 0.1}}}"
      - "bc-replay-1: {dpa_learner: {bc_replay: {enabled: true, lam: 1.0}}}"
      - "bc-replay-10: {dpa_learner: {bc_replay: {enabled: true, lam: 10.0}}}"
    baseline: B2/lam-0
    choose: false
    in_process: true
dpa_sim:
  ros__parameters:
    num_envs: 64
    physics_threads: 1
    tasks: [vanilla, backward]
    morphology_file: config/morphologies.yaml
    initial_task: vanilla
    switch_every: 1000000
dpa_learner:
  ros__parameters:
    total_env_steps: 2000000
    task_source: oracle
    task_input: true
    eval_every: 100000
    ppo:
      num_steps: 32
      num_minibatches: 4
      init_log_std: -1.0
      update_backend: eager
    anchor:
      lam: 0.0                # DPA's own penalty off: the baseline alone
      schedule: constant
      tasks: [vanilla, backward]
      tau: [1000.0, 1000.0]
dpa_evaluator:
  ros__parameters:
    eval_episodes: 5
dpa_up:
  ros__parameters:
    detector: false
    record: true
    analyse: true
    timeout_s: 0.0
