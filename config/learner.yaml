# Continual-learning run: the learner's parameters, and the sim's for `dpa train`.
# Used by `dpa train --config config/learner.yaml` and as a ROS parameter file.
dpa_learner:
  ros__parameters:
    total_env_steps: 20000000
    torch_threads: 1
    float_kernels: native     # or portable: kernels the same on every x86-64 CPU; ~15 % slower
    task_source: oracle       # or detector: follow /dpa/task_change of detector_method
    detector_method: dynamics
    task_input: false         # true: the policy also sees the task, a one-hot over anchor.tasks
    eval_every: 50000         # publish the policy for evaluation (evaluator_node / dpa train); 0: never
    eval_wait_s: 120.0
    checkpoint_every_s: 60.0  # dpa train (in-process): how often the run checkpoints for --resume
    ppo:
      seed: 0
      num_steps: 128          # x 16 envs = 2048 per update, as in Kaplanis et al.
      gamma: 0.99
      gae_lambda: 0.95
      learning_rate: 0.0003
      anneal_lr: false
      update_epochs: 10
      num_minibatches: 32     # minibatches of 64
      norm_adv: true
      clip_coef: 0.2
      clip_value_loss: true
      ent_coef: 0.0
      vf_coef: 0.5
      max_grad_norm: 0.5
      hidden_size: 64
      hidden_layers: 2
      init_log_std: 0.0
      obs_clip: 10.0
      reward_scaling: true
      reward_clip: 10.0
    anchor:
      lam: 1.0
      schedule: constant      # or linear, exponential, step, kl_target
      horizon: 1000000
      half_life: 250000.0
      kl_target: 0.1          # schedule kl_target: the KL(anchor || policy) budget lambda holds
      kl_step: 1.0            # its dual-ascent step per update
      combine: last
      tasks: [vanilla, bigleg]
      tau: [1000.0, 1000.0]
      default_tau: 1000.0     # for tasks not listed, e.g. the detector's task_0, task_1
      good_window: 10
      store_dir: anchors
      max_per_task: 5
    warm_start:
      enabled: false
      rate_limit: 0.5
    consolidation:            # Policy Consolidation (Kaplanis et al. 2019), the authors' settings
      enabled: false
      depth: 8
      omega: 4.0
      omega_12: 1.0
      beta: 0.5
dpa_sim:
  ros__parameters:
    num_envs: 16
    tasks: [vanilla, bigleg]
    initial_task: vanilla
    seed: 0
    switch_every: 1000000
