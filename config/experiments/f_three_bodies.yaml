# Experiment F: three bodies in a cycle, vanilla -> bigleg -> bigfoot -> vanilla -> ..., a
# switch every 1M env-steps, 6M per run (two cycles), with A's learner and evaluator. Does
# plain PPO forget each body while the other two are trained, and does the adaptive anchor
# (kl-0.2, A's) keep them? With three tasks the report adds every body's evaluated return at
# the end of each block (a row per block). bigfoot (config/morphologies.yaml): feet 50 %
# longer and 25 % thicker, nothing moved. One seed for a first look; float_kernels:
# portable, so its numbers do not depend on the x86-64 CPU. Run from the repository root
# (the morphology file's path is relative to it):
#   dpa sweep --config config/experiments/f_three_bodies.yaml --out /work/runs/F --serial
#   dpa report F=/work/runs/F=config/experiments/f_three_bodies.yaml --out /tmp/f
dpa_sweep:
  ros__parameters:
    seeds: [1]
    lambdas: [0.0]
    kl_targets: [0.2]         # A's: chosen before any result of A
    in_process: true          # one core a trial, resumable: two side by side on two cores
dpa_sim:
  ros__parameters:
    num_envs: 64
    physics_threads: 1        # one core per trial: two trials side by side beat one on two threads
    tasks: [vanilla, bigleg, bigfoot]
    initial_task: vanilla
    morphology_file: config/morphologies.yaml
    switch_every: 1000000     # the tasks in turn from vanilla (or: blocks, TASK:ENV_STEPS each)
dpa_learner:
  ros__parameters:
    total_env_steps: 6000000
    float_kernels: portable
    task_source: oracle
    eval_every: 100000
    ppo:
      update_backend: eager   # the update its archived runs ran (ppo.update_backend)
      num_steps: 32           # x 64 envs = 2048 per update, as in A
      num_minibatches: 4      # of 512
      init_log_std: -1.0
    anchor:
      schedule: constant
      tasks: [vanilla, bigleg, bigfoot]
      tau: [1000.0, 1000.0, 1000.0]
dpa_evaluator:
  ros__parameters:
    eval_episodes: 5
dpa_up:
  ros__parameters:
    detector: false
    record: true
    analyse: true
    timeout_s: 0.0
