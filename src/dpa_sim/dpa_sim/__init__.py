"""DPA cheetah simulator: morphologies, the batch core, Gymnasium envs, rendering and the sim node.

Importing the package registers `DPA/HalfCheetahVanilla-v0` and `DPA/HalfCheetahBigLeg-v0`.
"""

import os

# MuJoCo picks its OpenGL backend when it is first imported (its MUJOCO_GL): EGL, which Mesa
# provides in software, unless one is named or a display is there (then MuJoCo's GLFW).
if not os.environ.get("MUJOCO_GL") and not os.environ.get("DISPLAY"):
    os.environ["MUJOCO_GL"] = "egl"

from dpa_sim.gym_env import register_envs  # noqa: E402 (after the backend is chosen)

register_envs()
