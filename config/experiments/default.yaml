# The default experiment of `make run` / `dpa run`: DPA's run, through every node, while plain
# PPO (this file with lambda 0) trains in-process beside it (dpa_bringup.main_job). A pair
# that conflicts, as in experiment B2: one body, rewarded for running forward (vanilla), then
# backward, the task in the policy's input; 2 blocks of 256,000 env-steps. Plain PPO forgets
# vanilla while it learns backward; DPA's anchor (an adaptive weight, KL budget 0.2, as B2's
# kl-0.2) holds it. The tuned PPO of config/learner_tuned.yaml (initial action std 0.37, 64
# envs x 32 steps, 4 minibatches). Every 50,000 env-steps the evaluator runs the policy on
# both tasks (8 deterministic episodes each). The blocks are as short as still show it, on
# seed 0, which no reported experiment uses: a demo, not a result (docs/results has those).
# No detector: the two tasks share their dynamics, which is what the dynamics detector reads.
dpa_up:
  ros__parameters:
    detector: false
    record: true
    analyse: true
    timeout_s: 1200.0
dpa_sim:
  ros__parameters:
    num_envs: 64
    physics_threads: 1        # one core: plain PPO trains on the other
    tasks: [vanilla, backward]
    initial_task: vanilla
    seed: 0
    switch_every: 256000      # 4,000 steps of the 64 envs: the switch falls on a step
    camera_hz: 1.0            # env 0 in the bag, once a second: Foxglove shows it beside the events
dpa_learner:
  ros__parameters:
    total_env_steps: 512000
    task_source: oracle
    task_input: true
    eval_every: 50000
    ppo:
      seed: 0
      num_steps: 32           # x 64 envs = 2048 per update
      num_minibatches: 4      # of 512
      init_log_std: -1.0
    anchor:
      schedule: kl_target
      kl_target: 0.2
      lam: 0.0                # where the adaptive weight starts
      tasks: [vanilla, backward]
      tau: [1000.0, 1000.0]   # a candidate is good when its own evaluation reaches 1000
dpa_evaluator:
  ros__parameters:
    eval_episodes: 8          # tasks and episode length: the sim's (dpa up copies them)
    video_every: 1000000      # a video of each task at the first and the last evaluation: OUT/dpa/videos
dpa_recorder:
  ros__parameters:
    storage: mcap
    split_seconds: 120.0
