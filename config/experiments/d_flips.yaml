# Experiment D (docs/results): flipping onto the back or head, and the seed paper's four
# counter-measures. One body (vanilla), 1M env-steps a run, plain PPO with the initial action
# std of 1 (the defaults), under which a cheetah often learns to run on its back (4, 23 and
# 25 % of the last 40k env-steps on the floor in three probes, config/learner_tuned.yaml).
# Each setting changes one thing against `none`:
#   head-contact  -1 per env-step the head touches the floor
#   terminate     the episode ends when head or torso touches the floor
#   head-height   +1 x the head's height (m) per env-step: ~0.8 standing, ~0.1 on the back
#   warm-start    a rollout with more than half its env-steps on the floor is dropped and the
#                 last policy from before the flip is restored
#   low-std       the initial action std exp(-1) = 0.37 (config/learner_tuned.yaml)
# The penalty and bonus weights were chosen before any D run (a good runner earns ~6 per
# env-step), not tuned. Returns are the unshaped run + ctrl.
#   dpa sweep --config config/experiments/d_flips.yaml --out /work/runs/D --serial
dpa_sweep:
  ros__parameters:
    seeds: [1, 2, 3]
    lambdas: []
    kl_targets: []
    variants:
      - "none: {}"
      - "head-contact: {dpa_sim: {flip: {head_contact_penalty: 1.0}}}"
      - "terminate: {dpa_sim: {flip: {terminate_on_flip: true}}}"
      - "head-height: {dpa_sim: {flip: {head_height_bonus: 1.0}}}"
      - "warm-start: {dpa_learner: {warm_start: {enabled: true}}}"
      - "low-std: {dpa_learner: {ppo: {init_log_std: -1.0}}}"
    baseline: none
    in_process: true
dpa_sim:
  ros__parameters:
    num_envs: 64
    physics_threads: 1
    tasks: [vanilla]
    initial_task: vanilla
    switch_every: 0
dpa_learner:
  ros__parameters:
    total_env_steps: 1000000
    task_source: oracle
    eval_every: 100000
    ppo:
      update_backend: eager   # the update its archived runs ran (ppo.update_backend)
      num_steps: 32           # x 64 envs = 2048 per update, as in A
      num_minibatches: 4      # of 512
      init_log_std: 0.0
    anchor:
      lam: 0.0
      schedule: constant
      tasks: [vanilla]
      tau: [1000.0]
dpa_evaluator:
  ros__parameters:
    eval_episodes: 5
dpa_up:
  ros__parameters:
    detector: false
    record: true
    analyse: true
    timeout_s: 0.0
