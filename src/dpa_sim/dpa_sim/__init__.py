"""DPA cheetah simulator: morphologies, the batch core, Gymnasium envs and the sim node.

Importing the package registers `DPA/HalfCheetahVanilla-v0` and `DPA/HalfCheetahBigLeg-v0`.
"""

from dpa_sim.gym_env import register_envs

register_envs()
