# recorder_node parameters (ROS parameter file). Use with
#   ros2 run dpa_bringup recorder_node --ros-args --params-file config/recorder.yaml -p out_dir:=bags/run1
# Every parameter is described by `ros2 param describe /dpa_recorder <name>`; floats need a dot.
dpa_recorder:
  ros__parameters:
    # /dpa/step and /dpa/action (every env-step, high rate) are left out unless added here
    topics: [/dpa/task, /dpa/episode, /dpa/task_change, /dpa/flip, /dpa/learner/stats, /dpa/eval, /diagnostics,
             /dpa/camera/image/compressed]
    out_dir: ""                  # "": dpa_bag_<date>-<time> in the working directory
    storage: mcap                # or sqlite3
    split_bytes: 268435456       # 256 MiB of messages per split; 0: no limit
    split_seconds: 600.0         # receive time per split; 0: no limit
    repeat_latched: true         # each split starts with the current /dpa/task
    discovery_period_s: 1.0
    append: false                # true: a restarted recorder adds splits after the earlier ones
