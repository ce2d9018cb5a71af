"""A few PPO updates on the real cheetah batch, with a task switch and an anchor."""

import numpy as np
import torch

from dpa_learner.anchor_store import AnchorStore
from dpa_learner.config import PPOConfig
from dpa_learner.ppo import PPO
from dpa_learner.rollout_buffer import RolloutBuffer
from dpa_sim.morphology import shipped
from dpa_sim.robot_batch import RobotBatch

NUM_ENVS, NUM_STEPS = 4, 256


def collect(core, batch, ppo, buffer, generator, switch_at=None):
    """Fill the buffer from the sim; with `switch_at`, the body becomes BigLeg after that step."""
    buffer.clear()
    episodes = []
    while not buffer.full:
        obs = batch.obs
        actions, log_probs, values = ppo.policy.act(obs, generator)
        switch_to = shipped("bigleg") if buffer.step == switch_at else None
        batch, ended = core.step(np.clip(actions, -1.0, 1.0), switch_to=switch_to)
        episodes += ended
        with torch.no_grad():
            final_values = ppo.policy.value(torch.as_tensor(batch.final_obs, dtype=torch.float32)).numpy()
        buffer.add(
            obs, actions, log_probs, values, batch.reward, batch.terminated, batch.truncated, final_values
        )
    with torch.no_grad():
        last_values = ppo.policy.value(torch.as_tensor(batch.obs, dtype=torch.float32)).numpy()
    buffer.compute_advantages(last_values, ppo.config.gamma, ppo.config.gae_lambda)
    return batch, episodes


def test_a_few_updates_on_the_cheetah(tmp_path):
    core = RobotBatch(shipped("vanilla"), num_envs=NUM_ENVS, seed=0, max_episode_steps=200)
    ppo = PPO(core.obs_dim, core.act_dim, PPOConfig(num_steps=NUM_STEPS))
    buffer = RolloutBuffer(NUM_STEPS, NUM_ENVS, core.obs_dim, core.act_dim)
    generator = torch.Generator().manual_seed(0)
    store = AnchorStore(tmp_path / "anchors")
    start = {k: v.clone() for k, v in ppo.policy.state_dict().items()}

    batch, _ = core.reset()
    batch, episodes = collect(core, batch, ppo, buffer, generator)
    assert [e.length for e in episodes] == [200] * NUM_ENVS  # time limit: truncations were bootstrapped
    first = ppo.update(buffer, [], lam=0.0)
    entry = store.add(
        ppo.snapshot(), "vanilla", core.env_steps, score=float(np.mean([e.episode_return for e in episodes]))
    )

    anchors = [store.get(entry.id)]
    batch, _ = collect(core, batch, ppo, buffer, generator, switch_at=100)
    assert batch.task == "bigleg"
    second = ppo.update(buffer, anchors, lam=1.0)
    batch, _ = collect(core, batch, ppo, buffer, generator)
    third = ppo.update(buffer, anchors, lam=1.0)

    for stats in (first, second, third):
        # no cascade, no EWC, no replay: their stats are None
        unmeasured = ("kl_hidden", "ewc_penalty", "kl_replay")
        measured = {k: v for k, v in vars(stats).items() if k not in unmeasured}
        assert all(np.isfinite(v) for v in measured.values()), stats
        assert all(getattr(stats, k) is None for k in unmeasured), stats
    assert second.kl_anchor > 0 and third.kl_anchor_before > 0
    changed = [k for k, v in ppo.policy.state_dict().items() if not torch.equal(v, start[k])]
    assert "actor_log_std" in changed and "critic.4.weight" in changed and "obs_normalizer.mean" in changed
