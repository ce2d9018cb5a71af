# The protocol of Kaplanis et al. 2019 as the seed paper ran it: HalfCheetah <-> BigLeg every
# 1M env-steps, 20M in total, PPO 2x64, horizon 2048, 10 epochs, Adam 3e-4, oracle task
# changes; the anchor weight lambda in {0, 0.1, 1, 10} over 3 seeds.
#   dpa sweep --config config/experiments/paper_halfcheetah.yaml --out runs/paper
# The horizon of 2048 env-steps per update is gathered as 64 envs x 32 steps, in 4
# minibatches of 512 (config/learner.yaml's CleanRL setting is 16 x 128 in 32 of 64). That is
# 8x fewer gradient steps and 4x fewer messages per env-step. Its speed (`dpa bench train`)
# and its returns after 1M env-steps (`dpa bench quality --config` this file):
# docs/speed.md, docs/notes/measurements.md.
dpa_sweep:
  ros__parameters:
    seeds: [1, 2, 3]
    lambdas: [0.0, 0.1, 1.0, 10.0]
dpa_up:
  ros__parameters:
    detector: true
    record: true
    analyse: true
    timeout_s: 0.0
dpa_sim:
  ros__parameters:
    num_envs: 64
    physics_threads: 2        # MuJoCo steps the envs on both cores while the learner waits
    tasks: [vanilla, bigleg]
    initial_task: vanilla
    switch_every: 1000000
dpa_learner:
  ros__parameters:
    total_env_steps: 20000000
    task_source: oracle
    ppo:
      num_steps: 32           # x 64 envs = 2048 per update
      update_epochs: 10
      num_minibatches: 4      # of 512
      learning_rate: 0.0003
      max_grad_norm: 0.5
    anchor:
      schedule: constant
      tasks: [vanilla, bigleg]
      tau: [1000.0, 1000.0]
      good_window: 10
dpa_detector:
  ros__parameters:
    methods: [dynamics, reward, state_gmm]
dpa_recorder:
  ros__parameters:
    storage: mcap
    split_seconds: 3600.0
