dpa_evaluator:
  ros__parameters:
    eval_episodes: 5
dpa_learner:
  ros__parameters:
    anchor:
      schedule: constant
      tasks:
      - vanilla
      - bigleg
      tau:
      - 1000.0
      - 1000.0
      lam: 0.0
    eval_every: 100000
    float_kernels: portable
    ppo:
      init_log_std: -1.0
      num_minibatches: 4
      num_steps: 32
      seed: 3
    task_source: oracle
    total_env_steps: 20000000
    consolidation:
      enabled: true
dpa_sim:
  ros__parameters:
    initial_task: vanilla
    num_envs: 64
    physics_threads: 1
    switch_every: 1000000
    tasks:
    - vanilla
    - bigleg
    seed: 3
dpa_up:
  ros__parameters:
    analyse: true
    detector: false
    record: true
    timeout_s: 0.0
