# The embedded default experiment of `make run` / `dpa run` (about 5 minutes on 2 cores):
# 4 task blocks of 65,536 env-steps, vanilla -> bigleg -> vanilla -> bigleg, the anchor
# penalty at lambda = 1 with oracle task changes, the detectors and the recorder running.
# It is a smoke test of the whole system, far too short to learn to run well; see
# paper_halfcheetah.yaml for the paper's protocol.
dpa_up:
  ros__parameters:
    detector: true
    record: true
    analyse: true
    timeout_s: 900.0
dpa_sim:
  ros__parameters:
    num_envs: 16
    tasks: [vanilla, bigleg]
    initial_task: vanilla
    seed: 0
    switch_every: 65536
dpa_learner:
  ros__parameters:
    total_env_steps: 262144
    task_source: oracle
    ppo:
      seed: 0
    anchor:
      lam: 1.0
      schedule: constant
      tasks: [vanilla, bigleg]
      # A short run's policies stay far below the paper's level: here a policy is good once it
      # beats the random policy (about -300 per episode) clearly, so anchors exist to anchor to.
      tau: [-100.0, -100.0]
      good_window: 10
dpa_detector:
  ros__parameters:
    methods: [dynamics, reward, state_gmm]
    # Blocks of 65,536 env-steps are shorter than the default warm-up + calibration of a new
    # task's dynamics model (48k + 16k), so this short run gives it a smaller, faster-learning one.
    dynamics:
      hidden_size: 64
      warmup_steps: 16000
      warmup_train_every: 4
      calibration_steps: 4096
      confirm_steps: 1024
dpa_recorder:
  ros__parameters:
    storage: mcap
    split_seconds: 60.0
