"""DPA learner: PPO whose loss adds lambda(t) * KL(pi_anchor || pi_theta), ROS-free core.

Modules, in the order a newcomer might read them:

* config           the learner's typed configuration (PPOConfig, AnchorConfig, LearnerConfig, ...)
* obs_normalizer   running mean / variance of observations
* policy           the actor-critic (Gaussian actor, value critic) on raw observations
* rollout_buffer   T steps x N envs of transitions, and GAE
* snapshot         a frozen policy (weights + normaliser) and the KL of two Gaussians
* anchor_schedule  lambda(t) after a task switch
* loss_terms       the parts of the update's loss: PPO's objective, the DPA anchor, Policy
                   Consolidation's cascade (a baseline)
* ppo              the PPO update: minibatch steps on the sum of the loss terms
* good_policy      when a policy is good enough on a task to become an anchor
* anchor_store     anchors kept on disk across restarts
"""
