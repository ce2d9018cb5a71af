# The default experiment of `make run` / `dpa run` (about 8 minutes on 2 cores, all nodes and
# the evaluator running): the tuned PPO of config/learner_tuned.yaml (initial action std 0.37,
# 64 envs x 32 steps, 4 minibatches) learns to run on vanilla, then on BigLeg, twice:
# 4 blocks of 250,000 env-steps, vanilla -> bigleg -> vanilla -> bigleg. Every 50,000
# env-steps the evaluator runs the policy on BOTH bodies (8 deterministic episodes each), so
# the report shows what training one body does to the other (eval.png, forgetting and
# retention per task). The anchor penalty is on at lambda = 0.1 (lambda = 1 holds the policy so
# close to the anchor that it hardly learns the second body), with oracle task changes; the
# dynamics detector watches the stream and must catch every switch.
dpa_up:
  ros__parameters:
    detector: true
    record: true
    analyse: true
    timeout_s: 1200.0
dpa_sim:
  ros__parameters:
    num_envs: 64
    physics_threads: 2
    tasks: [vanilla, bigleg]
    initial_task: vanilla
    seed: 0
    switch_every: 250000
    camera_hz: 1.0            # env 0 in the bag, once a second: Foxglove shows it beside the events
dpa_learner:
  ros__parameters:
    total_env_steps: 1000000
    task_source: oracle
    eval_every: 50000
    ppo:
      seed: 0
      num_steps: 32           # x 64 envs = 2048 per update
      num_minibatches: 4      # of 512
      init_log_std: -1.0
    anchor:
      lam: 0.1
      schedule: constant
      tasks: [vanilla, bigleg]
      tau: [1000.0, 1000.0]   # a candidate is good when its own evaluation reaches 1000
dpa_evaluator:
  ros__parameters:
    eval_episodes: 8          # tasks, bodies and episode length: the sim's (dpa up copies them)
    video_every: 1000000      # a video of each body at the first and the last evaluation: OUT/videos
dpa_detector:
  ros__parameters:
    methods: [dynamics]
    # The default warm-up of a new body's dynamics model (48k env-steps + 16k of calibration)
    # fits blocks of 250k; a return to a known body is recognised within ~16k.
dpa_recorder:
  ros__parameters:
    storage: mcap
    split_seconds: 120.0
