"""Each robot's `vanilla` is its Gymnasium v5 env, step for step: observations, rewards and
their parts, terminated flags, resets (to 1e-9; HalfCheetah bit for bit)."""

import gymnasium
import mujoco
import numpy as np
import pytest

import dpa_sim  # noqa: F401  (registers the DPA envs)
from dpa_sim.morphology import shipped
from dpa_sim.robot_batch import RobotBatch

TOL = 1e-9
# Gymnasium's name of each reward part its info gives, per robot (the rest are zero)
GYMNASIUM_PARTS = {
    "run": "reward_forward",
    "ctrl": "reward_ctrl",
    "healthy": "reward_survive",
    "contact": "reward_contact",
}
ROBOT_IDS = {
    "halfcheetah": ("HalfCheetah-v5", "DPA/HalfCheetahVanilla-v0"),
    "hopper": ("Hopper-v5", "DPA/HopperVanilla-v0"),
    "walker2d": ("Walker2d-v5", "DPA/Walker2dVanilla-v0"),
    "ant": ("Ant-v5", "DPA/AntVanilla-v0"),
}


@pytest.mark.parametrize("seed", [0, 1, 12345])
@pytest.mark.parametrize("robot", list(ROBOT_IDS))
def test_vanilla_env_matches_gymnasium_v5_side_by_side(robot, seed):
    ref_id, our_id = ROBOT_IDS[robot]
    ref, ours = gymnasium.make(ref_id), gymnasium.make(our_id)
    obs_ref, _ = ref.reset(seed=seed)
    obs_ours, _ = ours.reset(seed=seed)
    np.testing.assert_allclose(obs_ours, obs_ref, rtol=0, atol=TOL)
    ref.action_space.seed(seed)
    ends = {"terminated": 0, "truncated": 0}
    steps = 2100 if robot == "halfcheetah" else 1000  # HalfCheetah: two whole episodes and a bit
    for t in range(steps):
        action = ref.action_space.sample()  # float32, as a Box space gives
        o1, r1, term1, trunc1, info1 = ref.step(action)
        o2, r2, term2, trunc2, info2 = ours.step(action)
        np.testing.assert_allclose(o2, o1, rtol=0, atol=TOL, err_msg=f"obs at step {t}")
        assert abs(r2 - r1) <= TOL, f"reward at step {t}: {r2} vs {r1}"
        assert (term2, trunc2) == (term1, trunc1), f"flags at step {t}"
        for part, theirs in GYMNASIUM_PARTS.items():
            assert abs(info2[f"reward_{part}"] - info1.get(theirs, 0.0)) <= TOL, f"{part} at step {t}"
        if robot in ("hopper", "walker2d"):
            assert info2["flipped"] == term1  # their fall is the unhealthy state
        if term1 or trunc1:
            ends["terminated" if term1 else "truncated"] += 1
            o1, _ = ref.reset()
            o2, _ = ours.reset()
            np.testing.assert_allclose(o2, o1, rtol=0, atol=TOL)
    if robot == "halfcheetah":
        assert ends == {"terminated": 0, "truncated": 2}  # it never terminates
    elif robot == "ant":  # random actions tip the ant over now and then, not on every seed
        assert sum(ends.values()) >= 1
    else:
        assert ends["terminated"] >= 5  # random actions fall: resets after termination are covered


@pytest.mark.parametrize("robot", ["halfcheetah", "hopper"])
def test_batch_env_i_is_the_gymnasium_env_seeded_with_seed_plus_i_and_reset_when_it_ends(robot):
    n, seed = 3, 40
    batch = RobotBatch(shipped("vanilla", robot), num_envs=n, seed=seed)
    first, _ = batch.reset()
    refs = [gymnasium.make(ROBOT_IDS[robot][0]) for _ in range(n)]
    obs = np.stack([env.reset(seed=seed + i)[0] for i, env in enumerate(refs)])
    np.testing.assert_allclose(first.obs, obs, rtol=0, atol=TOL)
    rng = np.random.default_rng(0)
    lengths, terminated = np.zeros(n, dtype=int), 0
    for t in range(300):
        actions = rng.uniform(-1, 1, size=(n, batch.act_dim))
        out, ended = batch.step(actions)
        lengths += 1
        by_env = {e.env: e for e in ended}
        for i, env in enumerate(refs):
            o, r, term, trunc, _ = env.step(actions[i])
            np.testing.assert_allclose(out.final_obs[i], o, rtol=0, atol=TOL, err_msg=f"env {i} step {t}")
            assert abs(out.reward[i] - r) <= TOL
            assert (out.terminated[i], out.truncated[i]) == (term, trunc)
            if term or trunc:  # the batch has reset env i in the same step, from its own stream
                episode = by_env[i]
                assert (episode.terminated, episode.length) == (term, lengths[i])
                o, _ = env.reset()
                lengths[i], terminated = 0, terminated + term
            else:
                assert i not in by_env
            np.testing.assert_allclose(out.obs[i], o, rtol=0, atol=TOL)
    assert terminated > 0 if robot == "hopper" else terminated == 0


def test_vanilla_model_is_gymnasiums_model_array_for_array():
    from dpa_sim.morphology import build_model
    from dpa_sim.robots import ROBOTS

    ours = build_model(shipped("vanilla"))
    ref = mujoco.MjModel.from_xml_path(str(ROBOTS["halfcheetah"].model_file))
    compared = 0
    for name in dir(ref):
        value = getattr(ref, name, None)
        if isinstance(value, np.ndarray) and value.dtype.kind == "f":
            np.testing.assert_array_equal(getattr(ours, name), value, err_msg=name)
            compared += 1
    assert compared > 50


def test_every_robot_renders_at_its_own_frame_rate_and_any_body_is_an_env(repo_root):
    for robot, (ref_id, our_id) in ROBOT_IDS.items():
        ours = gymnasium.make(our_id)
        assert ours.metadata["render_fps"] == gymnasium.make(ref_id).metadata["render_fps"], robot
    moon = gymnasium.make(
        "DPA/Robot-v0",
        robot="hopper",
        morphology="moon",
        morphology_file=str(repo_root / "config" / "morphologies.yaml"),
    )
    assert moon.unwrapped.model.opt.gravity[2] == pytest.approx(-1.62)
    assert moon.reset(seed=0)[0].shape == (11,) and moon.spec.max_episode_steps == 1000


def test_both_tasks_are_registered_with_their_model():
    for env_id, shin in (("DPA/HalfCheetahVanilla-v0", 0.15), ("DPA/HalfCheetahBigLeg-v0", 0.1875)):
        env = gymnasium.make(env_id)
        model = env.unwrapped.model
        assert isinstance(model, mujoco.MjModel)
        assert model.geom("bshin").size[1] == pytest.approx(shin)
        assert env.spec.max_episode_steps == 1000
        obs, _ = env.reset(seed=0)
        assert obs.shape == (17,) and env.action_space.shape == (6,)


def test_wrong_action_size_is_a_clear_error():
    env = gymnasium.make("DPA/HalfCheetahVanilla-v0", disable_env_checker=True)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="Action dimension mismatch"):
        env.step(np.zeros(5))
