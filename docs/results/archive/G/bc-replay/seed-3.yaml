dpa_sim:
  ros__parameters:
    robot: hopper
    num_envs: 64
    physics_threads: 1
    tasks:
    - vanilla
    - bigthigh
    initial_task: vanilla
    switch_every: 500000
    seed: 3
dpa_learner:
  ros__parameters:
    total_env_steps: 3000000
    float_kernels: portable
    task_source: oracle
    eval_every: 50000
    ppo:
      update_backend: eager
      num_steps: 32
      num_minibatches: 4
      init_log_std: -1.0
      seed: 3
    anchor:
      schedule: constant
      tasks:
      - vanilla
      - bigthigh
      tau:
      - 1500.0
      - 1500.0
      lam: 0.0
    bc_replay:
      enabled: true
      lam: 1.0
dpa_evaluator:
  ros__parameters:
    eval_episodes: 5
dpa_up:
  ros__parameters:
    detector: false
    record: true
    analyse: true
    timeout_s: 0.0
