# Experiment B (docs/results): a task pair where plain PPO forgets. Both tasks are the vanilla
# body; `backward` rewards running the other way (config/morphologies.yaml: run_direction -1),
# so what one task learns the other must unlearn. Otherwise experiment A's protocol: a switch
# every 1M env-steps, 6 blocks, the tuned learner, every task evaluated every 100k env-steps.
#   dpa sweep --config config/experiments/b_forward_backward.yaml --out /work/runs/B
#   dpa report A=/work/runs/A B=/work/runs/B --out docs/results
dpa_sweep:
  ros__parameters:
    seeds: [1, 2, 3, 4, 5]
    lambdas: [0.0, 1.0, 0.1]
    kl_targets: [0.2]
    # forward transfer's single-task reference (setting ref-backward: backward alone for one block);
    # vanilla needs none: every setting's first block is vanilla alone, the same for a seed
    references: [backward]
    # F: Policy Consolidation, as in experiment A (run it on its own with --lambdas
    # --kl-targets --references --variants pc)
    variants:
      - "pc: {dpa_learner: {consolidation: {enabled: true}, anchor: {lam: 0.0}}}"
    in_process: true
dpa_sim:
  ros__parameters:
    num_envs: 64
    physics_threads: 1
    tasks: [vanilla, backward]
    morphology_file: config/morphologies.yaml
    initial_task: vanilla
    switch_every: 1000000
dpa_learner:
  ros__parameters:
    total_env_steps: 6000000
    task_source: oracle
    eval_every: 100000
    ppo:
      update_backend: eager   # the update its archived runs ran (ppo.update_backend)
      num_steps: 32
      num_minibatches: 4
      init_log_std: -1.0
    anchor:
      schedule: constant
      tasks: [vanilla, backward]
      tau: [1000.0, 1000.0]
dpa_evaluator:
  ros__parameters:
    eval_episodes: 5
