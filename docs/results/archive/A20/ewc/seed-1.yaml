dpa_sim:
  ros__parameters:
    num_envs: 64
    physics_threads: 1
    tasks:
    - vanilla
    - bigleg
    initial_task: vanilla
    switch_every: 1000000
    seed: 1
dpa_learner:
  ros__parameters:
    total_env_steps: 20000000
    float_kernels: portable
    task_source: oracle
    eval_every: 100000
    ppo:
      update_backend: eager
      num_steps: 32
      num_minibatches: 4
      init_log_std: -1.0
      seed: 1
    anchor:
      schedule: constant
      tasks:
      - vanilla
      - bigleg
      tau:
      - 1000.0
      - 1000.0
      lam: 0.0
    ewc:
      enabled: true
      lam: 1000.0
dpa_evaluator:
  ros__parameters:
    eval_episodes: 5
dpa_up:
  ros__parameters:
    detector: false
    record: true
    analyse: true
    timeout_s: 0.0
