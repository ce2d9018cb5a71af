# Experiment H (docs/results): does the compiled update (`ppo.update_backend: compiled`, the
# default for new runs) learn as the eager one does? Plain PPO on vanilla alone for 1M
# env-steps, A's learner, the two backends side by side at seeds 1-5. They give other last
# bits, so the runs part from the first update on; the question is whether the returns differ
# beyond seed noise. Control experiment, declared before any run: the difference is the answer.
#   dpa sweep --config config/experiments/h_update_backend.yaml --out /work/runs/H --serial
dpa_sweep:
  ros__parameters:
    seeds: [1, 2, 3, 4, 5]
    lambdas: []
    kl_targets: []
    variants:
      - "eager: {dpa_learner: {ppo: {update_backend: eager}}}"
      - "compiled: {dpa_learner: {ppo: {update_backend: compiled}}}"
    baseline: eager
    choose: false
    in_process: true
dpa_sim:
  ros__parameters:
    num_envs: 64
    physics_threads: 1
    tasks: [vanilla]
    initial_task: vanilla
    switch_every: 0
dpa_learner:
  ros__parameters:
    total_env_steps: 1000000
    float_kernels: portable
    task_source: oracle
    eval_every: 100000
    ppo:
      num_steps: 32
      num_minibatches: 4
      init_log_std: -1.0
    anchor:
      lam: 0.0
      tasks: [vanilla]
      tau: [1000.0]
dpa_evaluator:
  ros__parameters:
    eval_episodes: 5
dpa_up:
  ros__parameters:
    detector: false
    record: true
    analyse: true
    timeout_s: 0.0
