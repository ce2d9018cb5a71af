# Experiment E (docs/results): experiment A's adaptive anchor (kl-0.2) with the task changes
# from the dynamics detector instead of the oracle. The learner is told only the detector's
# labels (task_0, task_1, ...), so its anchors and thresholds follow them; every change the
# detector reports goes to task_changes.jsonl in the run's folder. Compared with A's kl-0.2
# runs of the same seeds. In-process runs resume with the detector's state.
#   dpa sweep --config config/experiments/e_unsupervised.yaml --out /work/runs/E --serial
dpa_sweep:
  ros__parameters:
    seeds: [1, 2, 3]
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
dpa_up:
  ros__parameters:
    detector: true
    record: true
    analyse: true
    timeout_s: 0.0
