# detector_node parameters (ROS parameter file): every parameter at its default.
#   ros2 run dpa_detector detector_node --ros-args --params-file config/detector.yaml
#   ros2 param describe /dpa_detector dynamics.cusum_h
# Each method's parameters are explained in its module (dpa_detector/*_detector.py).
dpa_detector:
  ros__parameters:
    methods: [dynamics, reward, state_gmm]
    torch_threads: 1
    float_kernels: ''         # the environment's (dpa up, dpa train: the learner's); native or portable on its own
    step_queue_depth: 1000
    diagnostics_period_s: 1.0
    checkpoint_file: ''       # the detectors' state, to go on after a restart ('' = none; dpa up sets it)
    checkpoint_every_s: 60.0
    dynamics:
      seed: 0
      hidden_size: 128
      learning_rate: 0.001
      train_batch: 512
      buffer_size: 100000
      holdout_every: 5
      warmup_steps: 48000
      warmup_train_every: 16
      train_every: 128
      rollback_steps: 8192
      calibration_steps: 16384
      block_batches: 8
      env_trim: 0.25
      score_obs: [v_rootx]
      score_mean: true
      error_floor: 0.1
      stats_half_life: 50000
      cusum_k: 1.0
      cusum_h: 12.0
      z_clip: 5.0
      confirm_steps: 1024
      veto_z: 1.0
      rise_z: 2.0
      match_z: 5.0
      drop_z: 3.0
      strict_takeover: false  # true: while the current model explains the window, a takeover needs both signs
      max_tasks: 8
    reward: {min_episode_steps: 1000, reference_episodes: 32, min_reference: 32, min_relative_spread: 0.01,
      cusum_k: 1.0, cusum_h: 24.0}
    state_gmm: {warmup_steps: 32768, holdout_fraction: 0.25, max_fit_states: 8192, n_components: 8, covariance_type: full,
      reg_covar: 0.001, state_quantile: 0.99, window_steps: 4096, rate_margin: 1.5, probe_steps: 1024,
      seed: 0}
    flip: {flip_angle: 1.5707963267948966, use_contact: true, confirm_steps: 10, recover_steps: 5}
