"""N MuJoCo robots stepped together: the sim's ROS-free core.

Each env is exactly the robot's Gymnasium v5 env (same model, frame skip, reward, health,
reset noise and random stream for the same seed) on the body's edited model, plus fall ground
truth (`dpa_sim.robots`) and the optional flip counter-measures. One `step` advances all N
envs once and returns a `StepBatch`; an env whose episode ends (terminated: unhealthy, or a
fall with terminate_on_flip; truncated: the time limit) is reset in the same call, its last
observation kept in `final_obs`.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Iterator
from concurrent.futures import ThreadPoolExecutor

import mujoco
import numpy as np
from gymnasium.utils import seeding

from dpa_msgs_py.records import (
    REWARD_PARTS,
    UNSHAPED_REWARD_PARTS,
    EpisodeSummary,
    MalformedRecord,
    StepBatch,
)
from dpa_sim.config import FlipOptions
from dpa_sim.morphology import Morphology, build_model
from dpa_sim.robots import Robot

_RUN, _CTRL, _HEAD_CONTACT, _HEAD_HEIGHT, _HEALTHY, _CONTACT = (REWARD_PARTS.index(p) for p in REWARD_PARTS)
_INTEGRATION = mujoco.mjtState.mjSTATE_INTEGRATION  # what a bit-exact continuation needs
_UNSHAPED = [REWARD_PARTS.index(p) for p in UNSHAPED_REWARD_PARTS]


_FREE_QPOS, _FREE_QVEL = ("x", "y", "z", "qw", "qx", "qy", "qz"), ("vx", "vy", "vz", "wx", "wy", "wz")


def _coordinate_names(model: mujoco.MjModel, velocities: bool) -> list[str]:
    """One name per qpos (or qvel) entry: a hinge's or slide's joint name, a free joint's
    name with its coordinate (root_x, ..., root_qw, ...)."""
    names = []
    for j in range(model.njnt):
        joint = model.joint(j).name
        if model.jnt_type[j] == mujoco.mjtJoint.mjJNT_FREE:
            names += [f"{joint}_{c}" for c in (_FREE_QVEL if velocities else _FREE_QPOS)]
        else:
            names.append(joint)
    return names


def observation_names(model: mujoco.MjModel, robot: Robot) -> tuple[str, ...]:
    """qpos less the skipped ones, then qvel, named after their joints; then Ant's contact
    forces, named by body and component (the robot's Gymnasium v5 observation)."""
    names = _coordinate_names(model, False)[robot.skipped_qpos :]
    names += [f"v_{n}" for n in _coordinate_names(model, True)]
    if robot.contact_cost_weight:
        names += [f"cfrc_{b}_{k}" for b in range(1, model.nbody) for k in range(6)]
    return tuple(names)


def action_names(model: mujoco.MjModel) -> tuple[str, ...]:
    """Each actuator's name, or its joint's where it has none (Hopper's, Walker2d's, Ant's)."""
    joints = model.actuator_trnid[:, 0]
    return tuple(model.actuator(a).name or model.joint(joints[a]).name for a in range(model.nu))


class RobotBatch:
    def __init__(
        self,
        morphology: Morphology,
        num_envs: int = 1,
        seed: int | None = 0,
        flip: FlipOptions | None = None,
        max_episode_steps: int = 1000,
        autoreset: bool = True,
        physics_threads: int = 1,
    ) -> None:
        if physics_threads < 1:
            raise ValueError(f"physics_threads must be >= 1, got {physics_threads}")
        self.num_envs = num_envs
        self.flip = flip or FlipOptions()
        self.max_episode_steps = max_episode_steps  # 0: no time limit (a TimeLimit wrapper adds it)
        self.autoreset = autoreset
        self.env_steps = 0
        self.step_id = -1
        self._rngs = [seeding.np_random(None if seed is None else seed + i)[0] for i in range(num_envs)]
        # mj_step releases the GIL, so threads step envs in parallel: the calling thread and
        # physics_threads - 1 helpers. Each env's physics depends on its own MjData only: the
        # result is the same whichever thread steps it, in whatever order.
        self._helpers = min(physics_threads, num_envs) - 1
        self._pool = (
            ThreadPoolExecutor(self._helpers, thread_name_prefix="physics") if self._helpers else None
        )
        self._load(morphology)

    # --- model ----------------------------------------------------------------------------

    def _load(self, morphology: Morphology) -> None:
        self.morphology = morphology
        self.robot = robot = morphology.robot_spec
        if (self.flip.head_contact_penalty or self.flip.head_height_bonus) and not robot.head_geom:
            raise ValueError(
                f"the head counter-measures (head_contact_penalty, head_height_bonus) need a head; "
                f"{robot.name} has none"
            )
        self.model = build_model(morphology)
        m = self.model
        self.dt = m.opt.timestep * robot.frame_skip
        self.obs_names = observation_names(m, robot)
        self.action_names = action_names(m)
        self.obs_dim, self.act_dim = len(self.obs_names), m.nu
        self._datas = [mujoco.MjData(m) for _ in range(self.num_envs)]
        # Views into each MjData stay valid for its lifetime; taking them once keeps the
        # per-step loop free of attribute look-ups.
        self._envs = [(d, d.ctrl, d.qpos, d.qvel) for d in self._datas]
        self._fall_geoms = [m.geom(g).id for g in robot.fall_geoms]  # its first: the head, if any
        self._head = m.geom(robot.head_geom).id if robot.head_geom else -1
        self._forward_body = m.body(robot.forward_body).id if robot.forward_body else -1
        self._init_qpos = m.qpos0.copy()
        self._init_qvel = np.zeros(m.nv)
        n = self.num_envs
        self._qpos_all = np.zeros((n, m.nq))  # every env's state after its last step
        self._qvel_all = np.zeros((n, m.nv))
        # Ant: every body's external contact force (observed and costed) and its torso's x,
        # whose speed is the forward speed, as Gymnasium reads them after each step
        self._cfrc_all = np.zeros((n, m.nbody, 6)) if robot.contact_cost_weight else None
        self._body_x = np.zeros(n)
        self._episode_return = np.zeros(n)
        self._unshaped_return = np.zeros(n)
        self._length = np.zeros(n, dtype=np.int64)
        self._flip_steps = np.zeros(n, dtype=np.int64)

    def set_morphology(self, morphology: Morphology) -> tuple[StepBatch, list[EpisodeSummary]]:
        """Swap the body; every episode is cut (reported truncated) and all envs reset."""
        cut = self._cut_episodes()
        self._load(morphology)
        return self._reset_all(), cut

    # --- reset ----------------------------------------------------------------------------

    def _reset_env(self, i: int) -> None:
        m, d, rng, noise = self.model, self._datas[i], self._rngs[i], self.robot.reset_noise_scale
        mujoco.mj_resetData(m, d)
        # The same draws, in the same order, as the Gymnasium env's reset_model.
        d.qpos[:] = self._init_qpos + rng.uniform(low=-noise, high=noise, size=m.nq)
        if self.robot.qvel_noise == "normal":
            d.qvel[:] = self._init_qvel + noise * rng.standard_normal(m.nv)
        else:
            d.qvel[:] = self._init_qvel + rng.uniform(low=-noise, high=noise, size=m.nv)
        mujoco.mj_forward(m, d)
        self._copy_state(i, d)
        self._episode_return[i] = self._unshaped_return[i] = 0.0
        self._length[i] = self._flip_steps[i] = 0

    def reset(self, seed: int | None = None) -> tuple[StepBatch, list[EpisodeSummary]]:
        """Reset all envs (reseeding env i with seed + i when a seed is given)."""
        cut = self._cut_episodes()
        if seed is not None:
            self._rngs = [seeding.np_random(seed + i)[0] for i in range(self.num_envs)]
        return self._reset_all(), cut

    def reset_one(self, i: int, rng: np.random.Generator | None = None) -> np.ndarray:
        """Reset env i only (a Gymnasium env's reset); `rng` replaces its random stream."""
        if rng is not None:
            self._rngs[i] = rng
        self._reset_env(i)
        return self._observe()[i]

    def _reset_every_env(self) -> None:
        for i in range(self.num_envs):
            self._reset_env(i)

    def _reset_all(self) -> StepBatch:
        self._reset_every_env()
        self.step_id += 1
        n = self.num_envs
        zeros, false = np.zeros(n), np.zeros(n, dtype=bool)
        obs = self._observe()
        return StepBatch(
            step_id=self.step_id,
            obs=obs,
            final_obs=obs.copy(),
            action=np.zeros((n, self.act_dim)),
            reward=zeros,
            reward_parts=np.zeros((n, len(REWARD_PARTS))),
            terminated=false,
            truncated=false.copy(),
            flipped=false.copy(),
            pitch=self._pitch(),
            is_reset=True,
            task=self.morphology.name,
            env_steps=self.env_steps,
            obs_names=self.obs_names,
            action_names=self.action_names,
        )

    def _cut_episodes(self) -> list[EpisodeSummary]:
        ongoing = np.flatnonzero(self._length > 0)
        return [self._summary(int(i), terminated=False) for i in ongoing]

    # --- step -----------------------------------------------------------------------------

    def step(
        self,
        actions: np.ndarray,
        switch_to: Morphology | None = None,
        during: Callable[[], None] | None = None,
    ) -> tuple[StepBatch, list[EpisodeSummary]]:
        """Apply one action row per env; returns the batch and the episodes that ended.

        With `switch_to`, the body is swapped right after this step: every episode ends
        (truncated unless it terminated) and `obs` are the new body's first observations.
        `during` is called while the helper physics threads step (before the physics with one
        thread): work of the caller's that does not depend on this step, done in the meantime.
        """
        actions = self._checked(actions)
        n = self.num_envs
        x_before = self._forward_x()
        head_contact, touched = self._advance_all(actions, during)
        obs = self._observe()
        healthy = self._healthy()
        flipped = self._fallen(touched, healthy)
        parts = self._reward_parts(actions, x_before, head_contact, healthy)
        reward = parts.sum(axis=1)  # the parts a robot or its options lack are exact zeros

        self.env_steps += n
        self._episode_return += reward
        self._unshaped_return += parts[:, _UNSHAPED].sum(axis=1)
        self._length += 1
        self._flip_steps += flipped
        terminated = ~healthy | (flipped & self.flip.terminate_on_flip)
        truncated = ~terminated & (self._length >= self.max_episode_steps)
        if not self.max_episode_steps:
            truncated[:] = False
        pitch = self._pitch()
        ended: list[EpisodeSummary] = []
        final_obs = obs
        if self.autoreset and (terminated | truncated).any():
            for i in np.flatnonzero(terminated | truncated):
                ended.append(self._summary(int(i), terminated=bool(terminated[i])))
                self._reset_env(int(i))
            obs = self._observe()
        if switch_to is not None:
            ended += self._cut_episodes()
            truncated = ~terminated
            self._load(switch_to)
            self._reset_every_env()
            obs = self._observe()
        self.step_id += 1
        batch = StepBatch(
            step_id=self.step_id,
            obs=obs,
            final_obs=final_obs,
            action=actions.astype(np.float64),
            reward=reward,
            reward_parts=parts,
            terminated=terminated,
            truncated=truncated,
            flipped=flipped,
            pitch=pitch,
            task=self.morphology.name,
            env_steps=self.env_steps,
            obs_names=self.obs_names,
            action_names=self.action_names,
        )
        return batch, ended

    def _checked(self, actions: np.ndarray) -> np.ndarray:
        """The actions as a float array of one row per env; MalformedRecord otherwise. The
        control cost is taken in their own precision, as Gymnasium does (float32 actions from
        a Box space give a float32 cost)."""
        actions = np.asarray(actions)
        if not np.issubdtype(actions.dtype, np.floating):
            actions = actions.astype(np.float64)
        if actions.shape != (self.num_envs, self.act_dim):
            raise MalformedRecord(
                f"actions have shape {actions.shape}, expected {(self.num_envs, self.act_dim)}"
            )
        if not np.all(np.isfinite(actions)):
            raise MalformedRecord("actions contain NaN or Inf")
        return actions

    def _advance_all(
        self, actions: np.ndarray, during: Callable[[], None] | None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Every env's physics one step on, `during` beside it; each env's head contact and
        whether a fall geom touched the floor."""
        n = self.num_envs
        head_contact = np.zeros(n, dtype=bool)
        touched = np.zeros(n, dtype=bool)
        work = (actions, head_contact, touched)
        # Each env goes to whichever thread asks next: the helpers start at once and this
        # thread joins them once `during` is done, so no core idles beside it.
        envs = _EnvQueue(n)
        helpers = [self._pool.submit(self._advance, envs, *work) for _ in range(self._helpers)]
        try:
            if during is not None:
                during()  # mj_step releases the GIL: this runs beside the helpers' physics
            self._advance(envs, *work)
        finally:
            for helper in helpers:  # every env stepped (or the error raised) before returning
                helper.result()
        return head_contact, touched

    def _reward_parts(
        self, actions: np.ndarray, x_before: np.ndarray, head_contact: np.ndarray, healthy: np.ndarray
    ) -> np.ndarray:
        """Each env's reward by part (REWARD_PARTS) for the step that just ran."""
        n, robot = self.num_envs, self.robot
        head_z = self._head_height() if self.flip.head_height_bonus else np.zeros(n)
        parts = np.zeros((n, len(REWARD_PARTS)))
        parts[:, _RUN] = self.morphology.run_direction * (self._forward_x() - x_before) / self.dt
        parts[:, _CTRL] = -robot.ctrl_cost_weight * np.sum(np.square(actions), axis=1)
        parts[:, _HEAD_CONTACT] = -self.flip.head_contact_penalty * head_contact
        parts[:, _HEAD_HEIGHT] = self.flip.head_height_bonus * head_z
        parts[:, _HEALTHY] = robot.healthy_reward * healthy
        if self._cfrc_all is not None:
            forces = np.clip(self._cfrc_all, *robot.contact_force_range)
            parts[:, _CONTACT] = -robot.contact_cost_weight * np.sum(np.square(forces), axis=(1, 2))
        return parts

    def _forward_x(self) -> np.ndarray:
        """The x whose speed is rewarded: qpos[0], or the forward body's (Ant's torso)."""
        return (self._qpos_all[:, 0] if self._forward_body < 0 else self._body_x).copy()

    def _healthy(self) -> np.ndarray:
        if self.robot.healthy is None:
            return np.ones(self.num_envs, dtype=bool)
        return self.robot.healthy(self._qpos_all, self._qvel_all)

    def _fallen(self, touched: np.ndarray, healthy: np.ndarray) -> np.ndarray:
        """The robot's fall (dpa_sim.robots): a fall geom on the floor, unhealthy, or tilted over."""
        fallen = touched
        if self.robot.fall_when_unhealthy:
            fallen = fallen | ~healthy
        if self.robot.fall_tilt < np.inf:
            fallen = fallen | (self.robot.tilt(self._qpos_all, self._qvel_all) > self.robot.fall_tilt)
        return fallen

    def _advance(
        self, envs: Iterator[int], actions: np.ndarray, head_contact: np.ndarray, touched: np.ndarray
    ) -> None:
        """The hot loop, for the envs `envs` hands out: the action in, one mj_step (of
        frame_skip substeps), the state and the fall geoms' contacts out. The Python around
        each mj_step overlaps the other threads' physics (mj_step releases the GIL)."""
        m, skip, head, fall_geoms = self.model, self.robot.frame_skip, self._head, self._fall_geoms
        qpos_all, qvel_all = self._qpos_all, self._qvel_all
        forces = self._cfrc_all is not None or self._forward_body >= 0
        for i in envs:
            d, ctrl, qpos, qvel = self._envs[i]
            ctrl[:] = actions[i]
            mujoco.mj_step(m, d, nstep=skip)
            qpos_all[i] = qpos
            qvel_all[i] = qvel
            if forces:
                self._copy_forces(i, d)
            if fall_geoms and d.ncon:  # every contact is with the floor: the only geom others collide with
                geoms = d.contact.geom.ravel().tolist()
                head_contact[i] = head in geoms
                touched[i] = head_contact[i] or any(g in geoms for g in fall_geoms)

    def _copy_forces(self, i: int, d: mujoco.MjData) -> None:
        """Ant's contact forces and torso x after a step; Gymnasium computes the forces anew
        after every mj_step (mj_rnePostConstraint), and so does this."""
        mujoco.mj_rnePostConstraint(self.model, d)
        if self._cfrc_all is not None:
            self._cfrc_all[i] = d.cfrc_ext
        if self._forward_body >= 0:
            self._body_x[i] = d.xpos[self._forward_body, 0]

    def _copy_state(self, i: int, d: mujoco.MjData) -> None:
        """Env i's state into the batch's arrays (after a reset or a set state)."""
        self._qpos_all[i] = d.qpos
        self._qvel_all[i] = d.qvel
        if self._cfrc_all is not None:
            self._cfrc_all[i] = d.cfrc_ext
        if self._forward_body >= 0:
            self._body_x[i] = d.xpos[self._forward_body, 0]

    def _observe(self) -> np.ndarray:
        """The robot's Gymnasium v5 observation of every env: qpos less x (and y), qvel (clipped
        for Hopper and Walker2d), and Ant's clipped contact forces of every body but the world."""
        robot = self.robot
        qvel = (
            self._qvel_all
            if robot.qvel_clip == np.inf
            else np.clip(self._qvel_all, -robot.qvel_clip, robot.qvel_clip)
        )
        parts = [self._qpos_all[:, robot.skipped_qpos :], qvel]
        if self._cfrc_all is not None:
            forces = np.clip(self._cfrc_all[:, 1:], *robot.contact_force_range)
            parts.append(forces.reshape(self.num_envs, -1))
        return np.hstack(parts)

    def _pitch(self) -> np.ndarray:
        """The torso's angle from upright (dpa_sim.robots): the planar robots' pitch in [-pi, pi]
        (+-pi on the back), Ant's tilt in [0, pi]."""
        return self.robot.tilt(self._qpos_all, self._qvel_all)

    def _head_height(self) -> np.ndarray:
        return np.array([d.geom_xpos[self._head, 2] for d in self._datas])

    def set_state(self, i: int, qpos: np.ndarray, qvel: np.ndarray) -> None:
        """Put env i into a given physical state (tests, scripted starts); its episode goes on."""
        d = self._datas[i]
        d.qpos[:] = qpos
        d.qvel[:] = qvel
        mujoco.mj_forward(self.model, d)
        self._copy_state(i, d)

    def data(self, i: int) -> mujoco.MjData:
        return self._datas[i]

    # --- state ----------------------------------------------------------------------------

    def state_dict(self) -> dict:
        """Everything the coming steps depend on, as NumPy arrays and plain data: each env's
        MuJoCo integration state (mjSTATE_INTEGRATION, made for bit-exact continuation), its
        reset stream and its episode's counters; for Ant also what Gymnasium reads from the last
        step's forces and positions (they are not part of MuJoCo's integration state)."""
        physics = np.empty((self.num_envs, mujoco.mj_stateSize(self.model, _INTEGRATION)))
        for i, d in enumerate(self._datas):
            mujoco.mj_getState(self.model, d, physics[i], _INTEGRATION)
        return {
            "morphology": self.morphology.name,
            "env_steps": self.env_steps,
            "step_id": self.step_id,
            "physics": physics,
            "rngs": [rng.bit_generator.state for rng in self._rngs],
            "episode_return": self._episode_return.copy(),
            "unshaped_return": self._unshaped_return.copy(),
            "length": self._length.copy(),
            "flip_steps": self._flip_steps.copy(),
            "body_x": self._body_x.copy(),
            **({"contact_forces": self._cfrc_all.copy()} if self._cfrc_all is not None else {}),
        }

    def load_state_dict(self, state: dict, morphology: Morphology) -> None:
        """Go on from `state_dict()`; `morphology` is the body it names. ValueError if the
        state does not fit this batch (other body, env count or model)."""
        if morphology.name != state["morphology"]:
            raise ValueError(f"state is of body {state['morphology']!r}, given {morphology.name!r}")
        if morphology != self.morphology:
            self._load(morphology)
        physics = np.asarray(state["physics"], dtype=np.float64)
        expected = (self.num_envs, mujoco.mj_stateSize(self.model, _INTEGRATION))
        if physics.shape != expected or len(state["rngs"]) != self.num_envs:
            raise ValueError(f"state holds physics of shape {physics.shape}, this sim has {expected}")
        for i, d in enumerate(self._datas):
            mujoco.mj_setState(self.model, d, physics[i], _INTEGRATION)
            self._qpos_all[i] = d.qpos
            self._qvel_all[i] = d.qvel
            self._rngs[i].bit_generator.state = state["rngs"][i]
        self.env_steps, self.step_id = int(state["env_steps"]), int(state["step_id"])
        for name in ("episode_return", "unshaped_return", "length", "flip_steps"):
            getattr(self, f"_{name}")[:] = state[name]
        if "body_x" in state:  # states saved before robots other than HalfCheetah have none
            self._body_x[:] = state["body_x"]
        if self._cfrc_all is not None:
            self._cfrc_all[:] = state["contact_forces"]

    def _summary(self, i: int, terminated: bool) -> EpisodeSummary:
        return EpisodeSummary(
            env=i,
            task=self.morphology.name,
            episode_return=float(self._episode_return[i]),
            unshaped_return=float(self._unshaped_return[i]),
            length=int(self._length[i]),
            flip_steps=int(self._flip_steps[i]),
            terminated=terminated,
            env_steps=self.env_steps,
        )


class _EnvQueue:
    """The env indices 0 .. n-1, each handed out once, to whichever thread asks next."""

    def __init__(self, n: int) -> None:
        self._indices = iter(range(n))
        self._lock = threading.Lock()

    def __iter__(self) -> _EnvQueue:
        return self

    def __next__(self) -> int:
        with self._lock:
            return next(self._indices)
