dpa_detector:
  ros__parameters:
    dynamics:
      strict_takeover: true
dpa_evaluator:
  ros__parameters:
    eval_episodes: 5
dpa_learner:
  ros__parameters:
    anchor:
      schedule: kl_target
      tasks:
      - task_0
      - task_1
      tau:
      - 1000.0
      - 1000.0
      kl_target: 0.2
      lam: 0.0
    detector_method: dynamics
    eval_every: 100000
    ppo:
      init_log_std: -1.0
      num_minibatches: 4
      num_steps: 32
      seed: 6
    task_source: detector
    total_env_steps: 6000000
dpa_sim:
  ros__parameters:
    initial_task: vanilla
    num_envs: 64
    physics_threads: 1
    switch_every: 1000000
    tasks:
    - vanilla
    - bigleg
    seed: 6
dpa_up:
  ros__parameters:
    analyse: true
    detector: true
    record: true
    timeout_s: 0.0
