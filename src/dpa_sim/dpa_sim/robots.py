"""The robots a sim can run: Gymnasium v5's HalfCheetah, Hopper, Walker2d and Ant, each with
its v5 defaults (model file, frame skip, reward weights, reset noise, health), and what counts
as the robot having fallen.

A `Robot` is what stays fixed while the body changes: its vanilla body is the Gymnasium v5 env
step for step; the bodies (tasks) are edits of its model (`dpa_sim.morphology`). What differs
between robots in the step loop is said here by data (weights, ranges, which geoms count as a
fall) and two small functions of the state (health and tilt), so the batch core has one loop.

Falls ("flipped" in the stream, the evaluator's flipped share, the flip counter-measures):
* halfcheetah: head or torso on the floor (it never terminates by itself);
* hopper, walker2d: unhealthy (Gymnasium's health check, which also ends the episode);
* ant: the torso upside down (its z axis pointing below the horizon).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import gymnasium
import numpy as np

ASSETS = Path(gymnasium.__file__).parent / "envs" / "mujoco" / "assets"
INF = math.inf

# (qpos, qvel) of every env, (N, nq) and (N, nv) -> a per-env array
StateFunction = Callable[[np.ndarray, np.ndarray], np.ndarray]


@dataclass(frozen=True)
class Robot:
    name: str
    xml: str  # Gymnasium's model file, in its assets
    frame_skip: int
    ctrl_cost_weight: float
    reset_noise_scale: float
    qvel_noise: str  # "normal": scale x N(0, 1) (HalfCheetah, Ant); "uniform": +-scale
    skipped_qpos: int  # leading qpos left out of the observation: x (and y for Ant)
    healthy: StateFunction | None  # None: never unhealthy, never terminates by itself
    tilt: StateFunction  # the torso's angle from upright (rad; pitch for the planar robots)
    qvel_clip: float = INF  # |qvel| clipped to this in the observation (Hopper, Walker2d: 10)
    healthy_reward: float = 0.0  # per step while healthy
    contact_cost_weight: float = 0.0  # > 0: clipped external contact forces cost, and are observed
    contact_force_range: tuple[float, float] = (-1.0, 1.0)
    forward_body: str = ""  # "" : forward speed of qpos[0]; a body: of its x position (Ant)
    fall_geoms: tuple[str, ...] = ()  # geoms whose floor contact is a fall (HalfCheetah)
    fall_when_unhealthy: bool = False
    fall_tilt: float = INF  # a fall when the tilt passes this (Ant: pi / 2)
    head_geom: str = ""  # the geom the head counter-measures look at ("" : none)

    @property
    def model_file(self) -> Path:
        return ASSETS / self.xml

    @property
    def terminates(self) -> bool:
        return self.healthy is not None


def _pitch(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """The planar robots' rooty (qpos[2]) wrapped to [-pi, pi]: 0 upright, +-pi on the back."""
    rooty = qpos[:, 2]
    return np.arctan2(np.sin(rooty), np.cos(rooty))


def _quaternion_tilt(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """The free joint's body z axis against the world's: 0 upright, pi upside down."""
    w, x, y, z = qpos[:, 3], qpos[:, 4], qpos[:, 5], qpos[:, 6]
    zz = 1.0 - 2.0 * (x * x + y * y) / (w * w + x * x + y * y + z * z)
    return np.arccos(np.clip(zz, -1.0, 1.0))


def _inside(value: np.ndarray, low: float, high: float) -> np.ndarray:
    return (low < value) & (value < high)


def _hopper_healthy(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """Hopper-v5's is_healthy: every state but x and z within +-100, z > 0.7, |angle| < 0.2."""
    state = np.hstack([qpos[:, 2:], qvel])
    return (
        _inside(state, -100.0, 100.0).all(axis=1)
        & _inside(qpos[:, 1], 0.7, INF)
        & _inside(qpos[:, 2], -0.2, 0.2)
    )


def _walker_healthy(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """Walker2d-v5's is_healthy: 0.8 < z < 2, |angle| < 1."""
    return _inside(qpos[:, 1], 0.8, 2.0) & _inside(qpos[:, 2], -1.0, 1.0)


def _ant_healthy(qpos: np.ndarray, qvel: np.ndarray) -> np.ndarray:
    """Ant-v5's is_healthy: a finite state and 0.2 <= torso z <= 1 (bounds included)."""
    finite = np.isfinite(qpos).all(axis=1) & np.isfinite(qvel).all(axis=1)
    return finite & (0.2 <= qpos[:, 2]) & (qpos[:, 2] <= 1.0)


def _planar_walker(name: str, xml: str, healthy: StateFunction) -> Robot:
    """Hopper-v5 and Walker2d-v5 share every setting but the model and the health check."""
    return Robot(
        name,
        xml,
        frame_skip=4,
        ctrl_cost_weight=1e-3,
        reset_noise_scale=5e-3,
        qvel_noise="uniform",
        skipped_qpos=1,
        healthy=healthy,
        tilt=_pitch,
        qvel_clip=10.0,
        healthy_reward=1.0,
        fall_when_unhealthy=True,
    )


ROBOTS: dict[str, Robot] = {
    "halfcheetah": Robot(
        "halfcheetah",
        "half_cheetah.xml",
        frame_skip=5,
        ctrl_cost_weight=0.1,
        reset_noise_scale=0.1,
        qvel_noise="normal",
        skipped_qpos=1,
        healthy=None,
        tilt=_pitch,
        fall_geoms=("head", "torso"),
        head_geom="head",
    ),
    "hopper": _planar_walker("hopper", "hopper.xml", _hopper_healthy),
    "walker2d": _planar_walker("walker2d", "walker2d_v5.xml", _walker_healthy),
    "ant": Robot(
        "ant",
        "ant.xml",
        frame_skip=5,
        ctrl_cost_weight=0.5,
        reset_noise_scale=0.1,
        qvel_noise="normal",
        skipped_qpos=2,
        healthy=_ant_healthy,
        tilt=_quaternion_tilt,
        healthy_reward=1.0,
        contact_cost_weight=5e-4,
        forward_body="torso",
        fall_tilt=math.pi / 2,
    ),
}
DEFAULT_ROBOT = "halfcheetah"


def robot_named(name: str) -> Robot:
    """The robot called `name`; ValueError naming the known ones otherwise."""
    if name not in ROBOTS:
        raise ValueError(f"unknown robot {name!r}; known: {sorted(ROBOTS)}")
    return ROBOTS[name]
