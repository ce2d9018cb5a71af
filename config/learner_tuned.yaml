# A tuned PPO for HalfCheetah (issue 3's stretch): only what differs from the defaults of
# config/learner.yaml. One change does most of it: the actions' initial standard deviation
# is exp(-1) = 0.37 instead of 1.0. With std 1 most sampled actions are clipped to +-1, the
# cheetah flails, and it often learns to run on its back; with 0.37 it learns to run upright.
# The rest is the paper config's lean batching (64 envs x 32 steps, 4 minibatches).
# On vanilla after 1M env-steps, seeds 1-3: 6309, 6711, 6084, with head or torso on the floor
# in 3, 4 and 0.3 % of the last 40k env-steps (rl-zoo's tuned PPO: ~5800). With std 1 and
# the same batching (paper_halfcheetah.yaml): 1451, 1441, 2472, and 23, 25, 4 % on the floor.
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
