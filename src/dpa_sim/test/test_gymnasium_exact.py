"""`vanilla` is Gymnasium's HalfCheetah-v5, step for step (to 1e-9; in fact bit for bit)."""

import gymnasium
import mujoco
import numpy as np
import pytest

import dpa_sim  # noqa: F401  (registers the DPA envs)
from dpa_sim.cheetah_batch import CheetahBatch
from dpa_sim.morphology import PRESETS

TOL = 1e-9


@pytest.mark.parametrize("seed", [0, 1, 12345])
def test_vanilla_env_matches_halfcheetah_v5_side_by_side(seed):
    ref = gymnasium.make("HalfCheetah-v5")
    ours = gymnasium.make("DPA/HalfCheetahVanilla-v0")
    obs_ref, _ = ref.reset(seed=seed)
    obs_ours, _ = ours.reset(seed=seed)
    np.testing.assert_allclose(obs_ours, obs_ref, rtol=0, atol=TOL)
    ref.action_space.seed(seed)
    episodes = 0
    for t in range(2100):  # two whole episodes and a bit: covers truncation and reset
        action = ref.action_space.sample()  # float32, as a Box space gives
        o1, r1, term1, trunc1, _ = ref.step(action)
        o2, r2, term2, trunc2, _ = ours.step(action)
        np.testing.assert_allclose(o2, o1, rtol=0, atol=TOL, err_msg=f"obs at step {t}")
        assert abs(r2 - r1) <= TOL, f"reward at step {t}: {r2} vs {r1}"
        assert (term2, trunc2) == (term1, trunc1), f"flags at step {t}"
        if term1 or trunc1:
            episodes += 1
            o1, _ = ref.reset()
            o2, _ = ours.reset()
            np.testing.assert_allclose(o2, o1, rtol=0, atol=TOL)
    assert episodes == 2


def test_batch_env_i_is_halfcheetah_seeded_with_seed_plus_i():
    n, seed = 3, 40
    batch = CheetahBatch(PRESETS["vanilla"], num_envs=n, seed=seed)
    first, _ = batch.reset()
    refs = [gymnasium.make("HalfCheetah-v5") for _ in range(n)]
    obs = np.stack([env.reset(seed=seed + i)[0] for i, env in enumerate(refs)])
    np.testing.assert_allclose(first.obs, obs, rtol=0, atol=TOL)
    rng = np.random.default_rng(0)
    for t in range(300):
        actions = rng.uniform(-1, 1, size=(n, 6))
        out, _ = batch.step(actions)
        for i, env in enumerate(refs):
            o, r, *_ = env.step(actions[i])
            np.testing.assert_allclose(out.obs[i], o, rtol=0, atol=TOL, err_msg=f"env {i} step {t}")
            assert abs(out.reward[i] - r) <= TOL


def test_vanilla_model_is_gymnasiums_model_array_for_array():
    from dpa_sim.morphology import GYMNASIUM_CHEETAH_XML, build_model

    ours, ref = build_model(PRESETS["vanilla"]), mujoco.MjModel.from_xml_path(str(GYMNASIUM_CHEETAH_XML))
    compared = 0
    for name in dir(ref):
        value = getattr(ref, name, None)
        if isinstance(value, np.ndarray) and value.dtype.kind == "f":
            np.testing.assert_array_equal(getattr(ours, name), value, err_msg=name)
            compared += 1
    assert compared > 50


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
