# The detector probe's three-body stream (src/dpa_detector/README.md): experiment A's run
# with a third body, vanilla -> bigleg -> longlegs -> vanilla -> ..., to check that a body
# never seen gets a new label while returns get theirs back. Run from the repository root
# (the morphology file's path is relative to it):
#   python scripts/detector_probe.py record --config config/probes/three_bodies.yaml \
#       --seed 2 --lam 0 --switch-every 150000 --total-steps 900000 --out /work/runs/probe3
dpa_evaluator:
  ros__parameters:
    eval_episodes: 5
dpa_learner:
  ros__parameters:
    anchor:
      schedule: constant
      tasks:
      - vanilla
      - bigleg
      - longlegs
      tau:
      - 1000.0
      - 1000.0
      - 1000.0
    eval_every: 100000
    ppo:
      init_log_std: -1.0
      num_minibatches: 4
      num_steps: 32
    task_source: oracle
    total_env_steps: 6000000
dpa_sim:
  ros__parameters:
    initial_task: vanilla
    morphology_file: config/morphologies.yaml
    num_envs: 64
    physics_threads: 1
    switch_every: 1000000
    tasks:
    - vanilla
    - bigleg
    - longlegs
