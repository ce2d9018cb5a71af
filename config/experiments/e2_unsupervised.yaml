# Experiment E2 (docs/results): experiment E on new seeds (4-6), with the detector's rule as
# mended after E's seed 3: another task's model that fits the confirm window better takes it
# only when the current model no longer explains it (dpa_detector's strict_takeover:
# true; off by default). E's runs found that rule, so E2's runs are
# its test. As in E, the learner
# runs A's adaptive anchor (kl-0.2) told only the detector's labels (task_0, task_1, ...);
# every change goes to task_changes.jsonl and every alarm's decision to alarms.jsonl in the
# run's folder. Compared with A's kl-0.2 runs (the oracle's labels; seeds 1-5).
#   dpa sweep --config config/experiments/e2_unsupervised.yaml --out /work/runs/E2
dpa_sweep:
  ros__parameters:
    seeds: [4, 5, 6]           # not E's: those runs found the rule
    lambdas: []
    kl_targets: [0.2]         # A's adaptive anchor, its setting chosen before any result
    baseline: A/kl-0.2        # the report compares E with A's kl-0.2 runs (the oracle's labels)
    in_process: true
dpa_sim:
  ros__parameters:
    num_envs: 64
    physics_threads: 1
    tasks: [vanilla, bigleg]
    initial_task: vanilla
    switch_every: 1000000
dpa_learner:
  ros__parameters:
    total_env_steps: 6000000
    task_source: detector
    detector_method: dynamics
    eval_every: 100000
    ppo:
      update_backend: eager   # the update its archived runs ran (ppo.update_backend)
      num_steps: 32
      num_minibatches: 4
      init_log_std: -1.0
    anchor:
      schedule: constant
      tasks: [task_0, task_1]   # the detector's labels: task_0 is the first body (vanilla)
      tau: [1000.0, 1000.0]
dpa_evaluator:
  ros__parameters:
    eval_episodes: 5
dpa_detector:
  ros__parameters:
    dynamics:
      strict_takeover: true
dpa_up:
  ros__parameters:
    detector: true
    record: true
    analyse: true
    timeout_s: 0.0
