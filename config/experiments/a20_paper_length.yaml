# Experiment A20 (docs/results): A at the paper's length, 20 blocks of 1M env-steps (20M per
# run), vanilla <-> bigleg, A's learner and evaluator. Plain PPO (lam-0) against kl-0.2 and
# pc, A's anchored settings that forgot less on both tasks without a worse average
# performance: does what A found over 6 blocks hold over 20? Planned after A's results, with
# nothing tuned on them. float_kernels: portable, so its numbers do not depend on the x86-64
# CPU; so its first 6 blocks are not A's runs, which ran native kernels.
# pc was planned first; kl-0.2 was added when pc's runs proved longer than a session could
# hold, after lam-0 seed 1 alone had finished (run times: docs/notes/measurements.md).
# Seeds 4-5 were added later (the baselines issue asks 5 seeds a setting of the paper's protocol).
#   dpa sweep --config config/experiments/a20_paper_length.yaml --out /work/runs/A20 --serial
#   dpa report A20=/work/runs/A20=config/experiments/a20_paper_length.yaml --out /tmp/a20
dpa_sweep:
  ros__parameters:
    seeds: [1, 2, 3, 4, 5]
    lambdas: [0.0]
    kl_targets: [0.2]         # A's: chosen before any result of A
    variants:
      - "pc: {dpa_learner: {consolidation: {enabled: true}, anchor: {lam: 0.0}}}"
      # the baselines issue's "ewc if time allows": A's online EWC, its weight chosen in
      # experiment T on seed 101; added after pc's seeds 1-4 and every lam-0 and kl-0.2 run
      - "ewc: {dpa_learner: {ewc: {enabled: true, lam: 1000.0}, anchor: {lam: 0.0}}}"
    in_process: true          # one core a trial, resumable: two side by side on two cores
dpa_sim:
  ros__parameters:
    num_envs: 64
    physics_threads: 1
    tasks: [vanilla, bigleg]
    initial_task: vanilla
    switch_every: 1000000
dpa_learner:
  ros__parameters:
    total_env_steps: 20000000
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
      tasks: [vanilla, bigleg]
      tau: [1000.0, 1000.0]
dpa_evaluator:
  ros__parameters:
    eval_episodes: 5
dpa_up:
  ros__parameters:
    detector: false
    record: true
    analyse: true
    timeout_s: 0.0
