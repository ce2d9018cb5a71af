"""The evaluator's core on real MuJoCo bodies with a real (seeded, untrained) policy."""

import dataclasses

import numpy as np
import pytest
import torch

from dpa_evaluator.config import EvaluatorConfig
from dpa_evaluator.evaluation import episode_seed, evaluate_policy, snapshot_of
from dpa_learner.policy import ActorCritic
from dpa_msgs_py.policy_codec import policy_from_bytes, policy_to_bytes
from dpa_msgs_py.records import PolicyWeights

CONFIG = EvaluatorConfig(eval_episodes=3, max_episode_steps=60)


def weights(eval_index=0, seed=5, init_log_std=-1.0) -> PolicyWeights:
    policy = ActorCritic(17, 6, [16, 16], init_log_std=init_log_std, seed=seed)
    tensors = {k: v.detach().numpy().copy() for k, v in policy.state_dict().items()}
    return PolicyWeights(eval_index, 100_000, 49, "vanilla", seed, tensors)


def test_every_task_once_deterministic_then_stochastic_when_asked():
    results = evaluate_policy(weights(), dataclasses.replace(CONFIG, stochastic=True))
    assert [(r.task, r.deterministic) for r in results] == [
        ("vanilla", True),
        ("vanilla", False),
        ("bigleg", True),
        ("bigleg", False),
    ]
    for r in results:
        assert r.episodes == 3 and r.return_min <= r.return_mean <= r.return_max and r.return_std >= 0
        assert (r.eval_index, r.env_steps, r.update, r.trained_task) == (0, 100_000, 49, "vanilla")
        assert r.unshaped_return_mean == pytest.approx(r.return_mean)  # no counter-measure: unshaped
    assert results[0].return_mean != results[2].return_mean  # two bodies, two returns
    assert results[0].return_mean != results[1].return_mean  # the sampled policy acts otherwise


def test_the_same_message_gives_the_same_numbers_and_another_index_other_episodes():
    first = evaluate_policy(policy_from_bytes(policy_to_bytes(weights())), CONFIG)
    assert evaluate_policy(weights(), CONFIG) == first  # through the bytes or not: identical
    assert evaluate_policy(weights(eval_index=1), CONFIG)[0].return_mean != first[0].return_mean
    assert episode_seed(5, 0, "vanilla") != episode_seed(5, 0, "bigleg") != episode_seed(5, 1, "bigleg")


def test_the_deterministic_return_is_the_mean_actions_return():
    """A hand-rolled episode of one env with the mean action gives the evaluator's return."""
    import torch

    from dpa_sim.morphology import shipped
    from dpa_sim.robot_batch import RobotBatch

    w = weights()
    config = dataclasses.replace(CONFIG, eval_episodes=1, tasks=["vanilla"])
    (result,) = evaluate_policy(w, config)
    policy = snapshot_of(w)
    sim = RobotBatch(shipped("vanilla"), 1, seed=episode_seed(w.seed, 0, "vanilla"), max_episode_steps=60)
    batch, _ = sim.reset()
    total = 0.0
    for _ in range(60):
        mean = policy.distribution(torch.as_tensor(batch.obs, dtype=torch.float32)).mean.numpy()
        batch, _ = sim.step(np.clip(mean, -1, 1).astype(np.float64))
        total += float(batch.reward[0])
    assert result.return_mean == pytest.approx(total, abs=1e-9)


def test_flips_are_counted_with_termination_on_flip():
    flipping = dataclasses.replace(CONFIG, eval_episodes=4, max_episode_steps=400)
    flipping.flip = dataclasses.replace(flipping.flip, terminate_on_flip=True)
    results = evaluate_policy(weights(init_log_std=0.5), dataclasses.replace(flipping, stochastic=True))
    assert all(0.0 <= r.flipped_share <= 1.0 for r in results)


@pytest.mark.parametrize(
    "change, match",
    [
        ({"eval_episodes": 0}, "eval_episodes must be >= 1"),
        ({"tasks": ["vanilla", "giraffe"]}, "unknown task"),
        ({"tasks": []}, "at least one task"),
    ],
)
def test_bad_configuration_is_refused(change, match):
    with pytest.raises(ValueError, match=match):
        dataclasses.replace(EvaluatorConfig(), **change).validate()


def test_tensors_that_are_no_policy_are_refused():
    bad = weights()
    del bad.tensors["actor_log_std"]
    with pytest.raises(ValueError, match="actor-critic|ActorCritic"):
        evaluate_policy(bad, CONFIG)
    wrong = weights()
    wrong.tensors["critic.0.weight"] = np.zeros((3, 3), np.float32)
    with pytest.raises(ValueError, match="actor-critic|ActorCritic"):
        evaluate_policy(wrong, CONFIG)


def test_a_policy_that_sees_the_task_is_told_each_body_it_runs():
    """Its first layer ignores vanilla's slot and is thrown far off by bigleg's: on vanilla it
    runs as the same policy without task input, on bigleg it does not."""
    blind = ActorCritic(17, 6, [16, 16], init_log_std=-1.0, seed=5)
    seeing = ActorCritic(17, 6, [16, 16], init_log_std=-1.0, seed=5, task_names=("vanilla", "bigleg"))
    state = {k: v.clone() for k, v in blind.state_dict().items()}
    first = state["actor_mean.0.weight"]
    state["actor_mean.0.weight"] = torch.cat([first, torch.zeros(16, 1), torch.full((16, 1), 5.0)], dim=1)
    state["critic.0.weight"] = torch.cat([state["critic.0.weight"], torch.zeros(16, 2)], dim=1)
    state["task_names_utf8"] = seeing.state_dict()["task_names_utf8"]
    seeing.load_state_dict(state)

    def as_weights(policy):
        tensors = {k: v.detach().numpy().copy() for k, v in policy.state_dict().items()}
        return PolicyWeights(0, 100_000, 49, "vanilla", 5, tensors)

    config = dataclasses.replace(CONFIG, tasks=["vanilla", "bigleg"])
    (blind_vanilla, blind_bigleg), (seeing_vanilla, seeing_bigleg) = (
        evaluate_policy(policy_from_bytes(policy_to_bytes(as_weights(p))), config) for p in (blind, seeing)
    )
    # The same up to float rounding: the zero column changes the order of the first layer's
    # sums on some CPUs (seen: returns 4e-10 apart), and the physics carries that on.
    for field, value in dataclasses.asdict(blind_vanilla).items():
        expected = pytest.approx(value, rel=1e-6) if isinstance(value, float) else value
        assert getattr(seeing_vanilla, field) == expected, field
    assert seeing_bigleg.return_mean != pytest.approx(blind_bigleg.return_mean, rel=1e-3)
    other_tasks = ActorCritic(17, 6, [16, 16], seed=5, task_names=("vanilla", "backward"))
    with pytest.raises(ValueError, match="not 'bigleg'"):
        evaluate_policy(as_weights(other_tasks), config)
