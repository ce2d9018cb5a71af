# Experiment A (docs/results): the paper's task pair, vanilla <-> bigleg every 1M env-steps,
# with the tuned learner (config/learner_tuned.yaml: initial action std exp(-1), 64 envs x 32
# steps, 4 minibatches) and every task evaluated every 100k env-steps (5 deterministic
# episodes a body). 6 blocks (6M env-steps) per run, not the paper's 20: what fits this
# project's 2-core machine (see docs/results/README.md).
#   dpa sweep --config config/experiments/a_vanilla_bigleg.yaml --out /work/runs/A
#   dpa report /work/runs/A --out docs/results/a_vanilla_bigleg
dpa_sweep:
  ros__parameters:
    seeds: [1, 2, 3, 4, 5]
    lambdas: [0.0, 1.0, 0.1, 10.0]  # 10: the issue's "if time allows", added after the others ran
    kl_targets: [0.2]         # chosen before any result: ~10x the KL that lambda 1 held in a probe
    # forward transfer's single-task reference (setting ref-bigleg: bigleg alone for one block);
    # vanilla needs none: every setting's first block is vanilla alone, the same for a seed
    references: [bigleg]
    # F: Policy Consolidation (Kaplanis et al. 2019) with its authors' settings, no anchor;
    # ~2x a PPO run's time (`dpa bench update`): run it on its own with
    #   dpa sweep --config ... --lambdas --kl-targets --references --variants pc
    variants:
      - "pc: {dpa_learner: {consolidation: {enabled: true}, anchor: {lam: 0.0}}}"
      # the field's baselines (issue 44), their weights chosen in experiment T on seed 101:
      # online EWC and behaviour-cloning replay, each alone (no DPA anchor penalty)
      - "ewc: {dpa_learner: {ewc: {enabled: true, lam: 1000.0}, anchor: {lam: 0.0}}}"
      - "bc-replay: {dpa_learner: {bc_replay: {enabled: true, lam: 1.0}, anchor: {lam: 0.0}}}"
    in_process: true          # one core a trial, resumable: two side by side on two cores
dpa_sim:
  ros__parameters:
    num_envs: 64
    physics_threads: 1        # one core per trial: two trials side by side beat one on two threads
    tasks: [vanilla, bigleg]
    initial_task: vanilla
    switch_every: 1000000
dpa_learner:
  ros__parameters:
    total_env_steps: 6000000
    task_source: oracle
    eval_every: 100000
    ppo:
      update_backend: eager   # the update its archived runs ran (ppo.update_backend)
      num_steps: 32           # x 64 envs = 2048 per update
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
