# Experiment G (docs/results): A's question on a second robot. Gymnasium's Hopper-v5 (vanilla)
# <-> bigthigh (the thigh capsule x1.25, gym-extensions' HopperBigThigh), plain PPO (lam-0)
# against the adaptive anchor (kl-0.2, A's budget), 3 seeds each, with single-task references.
# The pair was picked before any Hopper run, by analogy with A's (one limb part x1.25 about its
# centre, the change under which plain PPO forgot on HalfCheetah), not on any numbers; if plain
# PPO does not forget here, that is G's answer. A's learner and 6 blocks, but of 500k env-steps
# (3M per run), not 1M: Hopper's physics (RK4, 4 substeps) costs ~3x HalfCheetah's per
# env-step, and this is what fits the sessions at hand. tau 1500 (an anchor must do better
# than standing still for a whole episode, which earns 1000). float_kernels: portable.
#   dpa sweep --config config/experiments/g_hopper.yaml --out /work/runs/G --serial
dpa_sweep:
  ros__parameters:
    seeds: [1, 2, 3]
    lambdas: [0.0]
    kl_targets: [0.2]
    references: [bigthigh]    # vanilla's is every setting's first block
    # the field's baselines (issue 44), as in A: their weights are A's, chosen on HalfCheetah
    # (experiment T, seed 101), not tuned on Hopper
    #   dpa sweep --config ... --lambdas --kl-targets --references --variants ewc bc-replay
    variants:
      - "ewc: {dpa_learner: {ewc: {enabled: true, lam: 1000.0}, anchor: {lam: 0.0}}}"
      - "bc-replay: {dpa_learner: {bc_replay: {enabled: true, lam: 1.0}, anchor: {lam: 0.0}}}"
    in_process: true
dpa_sim:
  ros__parameters:
    robot: hopper
    num_envs: 64
    physics_threads: 1
    tasks: [vanilla, bigthigh]
    initial_task: vanilla
    switch_every: 500000
dpa_learner:
  ros__parameters:
    total_env_steps: 3000000
    float_kernels: portable
    task_source: oracle
    eval_every: 50000
    ppo:
      update_backend: eager   # the update its archived runs ran (ppo.update_backend)
      num_steps: 32           # x 64 envs = 2048 per update, as in A
      num_minibatches: 4      # of 512
      init_log_std: -1.0
    anchor:
      schedule: constant
      tasks: [vanilla, bigthigh]
      tau: [1500.0, 1500.0]
dpa_evaluator:
  ros__parameters:
    eval_episodes: 5
dpa_up:
  ros__parameters:
    detector: false
    record: true
    analyse: true
    timeout_s: 0.0
