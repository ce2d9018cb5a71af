# Experiment B2 (docs/results): experiment B with the task in the policy's input. B's two
# tasks are one body with opposite rewards, and B's policy sees the state alone, so no policy
# can be good at both: plain PPO's forgetting there is forced, and an anchor can only trade
# one task for the other. Here the policy (actor and critic) also gets the task, a one-hot
# over anchor.tasks beside the state (task-incremental learning, the oracle's labels), so one
# policy can run forward on vanilla and backward on backward, and the question "does
# anchoring keep both?" has an answer that is not fixed in advance. The anchor is asked
# about its own task: its KL is taken at the rollout's states with the anchor's task's
# one-hot (dpa_learner/loss_terms/anchor_kl.py). Otherwise B's protocol.
#   dpa sweep --config config/experiments/b2_task_input.yaml --out /work/runs/B2
dpa_sweep:
  ros__parameters:
    seeds: [1, 2, 3, 4, 5]
    lambdas: [0.0, 1.0, 0.1]
    kl_targets: [0.2]
    # forward transfer's single-task reference: backward alone for one block, seeing the task too
    references: [backward]
    variants:
      - "pc: {dpa_learner: {consolidation: {enabled: true}, anchor: {lam: 0.0}}}"
      # the field's baselines (issue 44), their weights chosen in experiment T on seed 101:
      # online EWC and behaviour-cloning replay, each alone (no DPA anchor penalty)
      - "ewc: {dpa_learner: {ewc: {enabled: true, lam: 1000.0}, anchor: {lam: 0.0}}}"
      - "bc-replay: {dpa_learner: {bc_replay: {enabled: true, lam: 1.0}, anchor: {lam: 0.0}}}"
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
    task_input: true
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
