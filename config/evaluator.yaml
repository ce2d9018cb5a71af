# evaluator_node: every policy the learner publishes on /dpa/policy, evaluated on every task's body.
#   ros2 run dpa_evaluator evaluator_node --ros-args --params-file config/evaluator.yaml
# `dpa up` and `dpa train` take robot, tasks, morphology_file, max_episode_steps and flip from the sim's
# section of the experiment file, so the evaluated bodies are the trained ones; but never
# terminate_on_flip: an evaluation episode always runs its whole length.
dpa_evaluator:
  ros__parameters:
    eval_episodes: 8          # episodes per task and policy, side by side
    stochastic: false         # also the sampled policy (the deterministic one always)
    robot: halfcheetah
    tasks: [vanilla, bigleg]
    morphology_file: ''
    max_episode_steps: 1000
    flip:
      head_contact_penalty: 0.0
      terminate_on_flip: false
      head_height_bonus: 0.0
    out_dir: ''               # eval.jsonl and TensorBoard scalars here ('' = none)
    video_every: 0            # > 0: a video per task at the first evaluation and every this many env-steps
    video_dir: ''             # where the videos go ('' = OUT_DIR/videos)
    torch_threads: 1
    float_kernels: ''         # the environment's (dpa up, dpa train: the learner's); native or portable on its own
    nice: 10                  # below training's CPU priority: evaluates in what training leaves idle
