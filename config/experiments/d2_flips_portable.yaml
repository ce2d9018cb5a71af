# Experiment D2 (docs/results): D's baseline (none) and the setting that flipped less at a
# higher return (terminate), run again with `float_kernels: portable` so the runs repeat on any
# x86-64 CPU and keep their final policies, which D's runs (native kernels, an unrecorded CPU,
# archived before runs kept a policy) cannot give. The same file as D otherwise, the same seeds:
# a replication of D's answer for terminate, declared before any D2 run, and the runs whose
# seed-1 policies the report draws (does the cheetah end on its back under none, upright under
# terminate?). Control experiment: the difference is the question.
#   dpa sweep --config config/experiments/d2_flips_portable.yaml --out /work/runs/D2 --serial
dpa_sweep:
  ros__parameters:
    seeds: [1, 2, 3]
    lambdas: []
    kl_targets: []
    variants:
      - "none: {}"
      - "terminate: {dpa_sim: {flip: {terminate_on_flip: true}}}"
    baseline: none
    choose: false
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
    float_kernels: portable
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
