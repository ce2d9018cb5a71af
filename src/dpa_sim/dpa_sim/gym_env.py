"""The DPA robots and bodies as Gymnasium environments, for SB3 / CleanRL users.

`DPA/HalfCheetahVanilla-v0`, `DPA/HopperVanilla-v0`, `DPA/Walker2dVanilla-v0` and
`DPA/AntVanilla-v0` are Gymnasium's v5 envs step for step; `DPA/HalfCheetahBigLeg-v0` is the
cheetah on the BigLeg body, and any body runs as `gymnasium.make("DPA/Robot-v0", robot=...,
morphology=...)`. `render_mode="rgb_array"` gives frames (`dpa_sim.rendering`), `"human"`
MuJoCo's viewer where there is a display. Every env is one env of the batch core
(`RobotBatch`), so the Gymnasium envs and the sim node run the very same code.
"""

from __future__ import annotations

from typing import Any

import gymnasium
import numpy as np
from gymnasium import spaces

from dpa_msgs_py.records import REWARD_PARTS
from dpa_sim.config import FlipOptions
from dpa_sim.morphology import Morphology, resolve_morphologies
from dpa_sim.rendering import HEIGHT, WIDTH, FrameRenderer, open_viewer
from dpa_sim.robot_batch import RobotBatch
from dpa_sim.robots import DEFAULT_ROBOT

# Gymnasium id -> (robot, body)
ENV_IDS = {
    "DPA/HalfCheetahVanilla-v0": ("halfcheetah", "vanilla"),
    "DPA/HalfCheetahBigLeg-v0": ("halfcheetah", "bigleg"),
    "DPA/HopperVanilla-v0": ("hopper", "vanilla"),
    "DPA/Walker2dVanilla-v0": ("walker2d", "vanilla"),
    "DPA/AntVanilla-v0": ("ant", "vanilla"),
}
ANY_BODY_ID = "DPA/Robot-v0"


class RobotEnv(gymnasium.Env):
    metadata = {"render_modes": ["rgb_array", "human"], "render_fps": 20}

    def __init__(
        self,
        morphology: str | Morphology = "vanilla",
        morphology_file: str = "",
        flip: FlipOptions | dict | None = None,
        render_mode: str | None = None,
        width: int = WIDTH,
        height: int = HEIGHT,
        robot: str = DEFAULT_ROBOT,
    ) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}"
            )
        self.render_mode, self._size = render_mode, (width, height)
        self._renderer: FrameRenderer | None = None
        self._viewer = None
        if isinstance(morphology, str):
            morphology = resolve_morphologies([morphology], morphology_file, robot)[morphology]
        if isinstance(flip, dict):
            flip = FlipOptions(**flip)
        # The time limit is Gymnasium's TimeLimit wrapper (max_episode_steps at registration).
        self._core = RobotBatch(
            morphology, num_envs=1, seed=None, flip=flip, max_episode_steps=0, autoreset=False
        )
        self.model = self._core.model
        self.data = self._core.data(0)
        self.frame_skip = morphology.robot_spec.frame_skip
        self.dt = self._core.dt
        # one frame per env-step, as Gymnasium's envs say
        self.metadata = {**self.metadata, "render_fps": int(np.round(1.0 / self.dt))}
        low, high = self.model.actuator_ctrlrange.copy().astype(np.float32).T
        self.action_space = spaces.Box(low=low, high=high, dtype=np.float32)
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(self._core.obs_dim,), dtype=np.float64)

    def reset(
        self, *, seed: int | None = None, options: dict | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        obs = self._core.reset_one(0, rng=self.np_random)
        return obs, {"x_position": float(self.data.qpos[0])}

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        action = np.asarray(action)
        if action.shape != self.action_space.shape:
            raise ValueError(
                f"Action dimension mismatch. Expected {self.action_space.shape}, found {action.shape}"
            )
        batch, _ = self._core.step(action[None, :])
        info = {f"reward_{p}": float(batch.reward_parts[0, k]) for k, p in enumerate(REWARD_PARTS)}
        info.update(
            x_position=float(self.data.qpos[0]),
            x_velocity=float(batch.reward_parts[0, 0]),
            flipped=bool(batch.flipped[0]),
            pitch=float(batch.pitch[0]),
            unshaped_reward=float(batch.unshaped_reward[0]),
        )
        return batch.obs[0], float(batch.reward[0]), bool(batch.terminated[0]), False, info

    def render(self) -> np.ndarray | None:
        """rgb_array: the frame of the current state (height x width x 3, uint8), the camera
        following the torso; human: the state in MuJoCo's viewer window. RenderError when
        this machine cannot render."""
        if self.render_mode == "rgb_array":
            if self._renderer is None:
                self._renderer = FrameRenderer(self.model, *self._size)
            return self._renderer.render(self.data)
        if self.render_mode == "human":
            if self._viewer is None:
                self._viewer = open_viewer(self.model, self.data)
            self._viewer.sync()
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        if self._viewer is not None:
            self._viewer.close()
            self._viewer = None


def register_envs() -> None:
    for env_id, kwargs in [
        *((env_id, {"robot": robot, "morphology": body}) for env_id, (robot, body) in ENV_IDS.items()),
        (ANY_BODY_ID, {}),
    ]:
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id, entry_point="dpa_sim.gym_env:RobotEnv", kwargs=kwargs, max_episode_steps=1000
            )
