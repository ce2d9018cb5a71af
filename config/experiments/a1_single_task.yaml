# Experiment A1 (docs/results): A's control with no task switch. In A, Policy Consolidation
# (pc) learned vanilla's first block more slowly than plain PPO yet ended higher. This asks
# whether it ends higher on one task alone too (an optimiser effect, not consolidation): A's
# learner settings, vanilla only, 6M env-steps, plain PPO (lam-0) against pc. Planned before
# any A1 run, after A's results: a check of A's answer, not a tuned setting.
#   dpa sweep --config config/experiments/a1_single_task.yaml --out /work/runs/A1 --serial
#   dpa report A1=/work/runs/A1=config/experiments/a1_single_task.yaml --out /tmp/a1
dpa_sweep:
  ros__parameters:
    seeds: [1, 2, 3]
    lambdas: [0.0]
    kl_targets: []
    variants:
      - "pc: {dpa_learner: {consolidation: {enabled: true}, anchor: {lam: 0.0}}}"
    choose: false             # a control: the report shows the difference, it picks no setting
    in_process: true          # one core a trial, resumable: two side by side on two cores
dpa_sim:
  ros__parameters:
    num_envs: 64
    physics_threads: 1
    tasks: [vanilla]
    initial_task: vanilla
    switch_every: 0
dpa_learner:
  ros__parameters:
    total_env_steps: 6000000
    task_source: oracle
    eval_every: 100000
    ppo:
      update_backend: eager   # the update its archived runs ran (ppo.update_backend)
      num_steps: 32           # x 64 envs = 2048 per update, as in A
      num_minibatches: 4      # of 512
      init_log_std: -1.0
    anchor:
      schedule: constant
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
