dpa_evaluator:
  ros__parameters:
    eval_episodes: 5
dpa_learner:
  ros__parameters:
    anchor:
      schedule: constant
      tasks:
      - vanilla
      - backward
      tau:
      - 1000.0
      - 1000.0
      lam: 0.1
    eval_every: 100000
    ppo:
      init_log_std: -1.0
      num_minibatches: 4
      num_steps: 32
      seed: 5
    task_source: oracle
    total_env_steps: 6000000
dpa_sim:
  ros__parameters:
    initial_task: vanilla
    morphology_file: config/morphologies.yaml
    num_envs: 64
    physics_threads: 1
    switch_every: 1000000
    tasks:
    - vanilla
    - backward
    seed: 5
