# sim_node parameters (ROS parameter file). Use with
#   ros2 run dpa_sim sim_node --ros-args --params-file config/sim.yaml
# Every parameter is described by `ros2 param describe /dpa_sim <name>`; floats need a dot.
dpa_sim:
  ros__parameters:
    robot: halfcheetah           # or hopper, walker2d, ant: every task is a body of it (dpa_sim/bodies.yaml)
    num_envs: 16
    tasks: [vanilla, bigleg]
    initial_task: vanilla
    morphology_file: ""          # e.g. config/morphologies.yaml for more bodies
    seed: 0
    switch_every: 0              # env-steps; the tasks in turn from initial_task; the paper switches every 1000000
    blocks: []                   # or instead: ["vanilla:1000000", "bigleg:500000", ...], in order then again
    max_episode_steps: 1000
    physics_threads: 1           # 2: step the physics on both cores (same results)
    autostep_hz: 0.0             # 0: lockstep with the learner
    idle_action: zero
    camera_hz: 0.0               # > 0: env 0 as JPEG on /dpa/camera/image/compressed this many times a second
    camera_width: 320
    camera_height: 240
    diagnostics_period_s: 1.0
    wait_for_recorder_s: 0.0     # dpa up: 60, so the bag misses no episode of a short run
    flip:
      head_contact_penalty: 0.0
      terminate_on_flip: false
      head_height_bonus: 0.0
    progress_file: ""            # dpa up: OUT/sim_progress.json, so a restarted sim goes on where it was
