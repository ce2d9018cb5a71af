# A tuned PPO for HalfCheetah (issue 3's stretch): only what differs from the defaults of
# config/learner.yaml. One change does most of it: the actions' initial standard deviation
# is exp(-1) = 0.37 instead of 1.0. With std 1 most sampled actions are clipped to +-1, the
# cheetah flails, and it often learns to run on its back; with 0.37 it learns to run upright.
# The rest is the paper config's lean batching (64 envs x 32 steps, 4 minibatches).
# On vanilla after 1M env-steps it scores about 6,400, against about 1,800 with std 1 and the
# same batching (per seed, and time on the floor: docs/notes/measurements.md).
#   dpa bench quality --config config/learner_tuned.yaml
#   dpa train --config config/learner_tuned.yaml --out runs/tuned
dpa_learner:
  ros__parameters:
    ppo:
      num_steps: 32           # x 64 envs = 2048 per update
      num_minibatches: 4      # of 512
      init_log_std: -1.0
dpa_sim:
  ros__parameters:
    num_envs: 64
    physics_threads: 2
