dpa_sim:
  ros__parameters:
    num_envs: 64
    physics_threads: 1
    tasks:
    - vanilla
    - backward
    morphology_file: config/morphologies.yaml
    initial_task: vanilla
    switch_every: 1000000
    seed: 5
dpa_learner:
  ros__parameters:
    total_env_steps: 6000000
    task_source: oracle
    task_input: true
    eval_every: 100000
    ppo:
      update_backend: eager
      num_steps: 32
      num_minibatches: 4
      init_log_std: -1.0
      seed: 5
    anchor:
      schedule: constant
      tasks:
      - vanilla
      - backward
      tau:
      - 1000.0
      - 1000.0
      lam: 0.0
    bc_replay:
      enabled: true
      lam: 1.0
dpa_evaluator:
  ros__parameters:
    eval_episodes: 5
