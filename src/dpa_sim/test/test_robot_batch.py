import time

import numpy as np
import pytest

from dpa_msgs_py.records import REWARD_PARTS, MalformedRecord
from dpa_sim.config import FlipOptions
from dpa_sim.morphology import shipped
from dpa_sim.robot_batch import RobotBatch

HEAD_CONTACT, HEAD_HEIGHT = REWARD_PARTS.index("head_contact"), REWARD_PARTS.index("head_height")


def upside_down(batch: RobotBatch, i: int) -> None:
    qpos = batch.data(i).qpos.copy()
    qpos[1], qpos[2] = -0.6, np.pi  # rootz low, rooty half a turn: on its back
    batch.set_state(i, qpos, np.zeros(batch.model.nv))


def run(batch: RobotBatch, steps: int, actions=None):
    zeros = np.zeros((batch.num_envs, batch.act_dim))
    out = ended = None
    all_ended = []
    for _ in range(steps):
        out, ended = batch.step(zeros if actions is None else actions)
        all_ended += ended
    return out, all_ended


def test_same_seed_same_numbers_different_seed_different_numbers():
    actions = np.random.default_rng(3).uniform(-1, 1, size=(50, 4, 6))

    def rollout(seed):
        b = RobotBatch(shipped("bigleg"), num_envs=4, seed=seed)
        b.reset()
        return np.stack([b.step(a)[0].obs for a in actions])

    np.testing.assert_array_equal(rollout(5), rollout(5))
    assert not np.allclose(rollout(5), rollout(6))


def test_physics_threads_give_the_same_numbers_as_one():
    actions = np.random.default_rng(4).uniform(-1, 1, size=(300, 5, 6))

    def rollout(threads):
        b = RobotBatch(shipped("vanilla"), num_envs=5, seed=2, physics_threads=threads, max_episode_steps=120)
        b.reset()
        batches = [b.step(a)[0] for a in actions]  # random actions flip some; episodes end and reset
        return np.stack(
            [np.hstack([x.obs, x.final_obs, x.reward[:, None], x.flipped[:, None]]) for x in batches]
        )

    one = rollout(1)
    np.testing.assert_array_equal(rollout(2), one)
    np.testing.assert_array_equal(rollout(3), one)  # uneven chunks (1 + 2 + 2 envs)
    with pytest.raises(ValueError, match="physics_threads"):
        RobotBatch(shipped("vanilla"), num_envs=2, physics_threads=0)


@pytest.mark.parametrize("threads", [1, 2])
def test_work_done_during_a_step_runs_once_and_changes_nothing(threads):
    actions = np.random.default_rng(5).uniform(-1, 1, size=(40, 4, 6))
    plain = RobotBatch(shipped("vanilla"), num_envs=4, seed=1, physics_threads=threads)
    busy = RobotBatch(shipped("vanilla"), num_envs=4, seed=1, physics_threads=threads)
    plain.reset(), busy.reset()
    calls = []
    for a in actions:
        expected = plain.step(a)[0]
        got = busy.step(a, during=lambda: calls.append(np.square(np.arange(1000.0)).sum()))[0]
        np.testing.assert_array_equal(got.obs, expected.obs)
        np.testing.assert_array_equal(got.reward, expected.reward)
    assert len(calls) == len(actions)


def test_a_slow_or_failing_during_leaves_every_env_stepped_once():
    # With two threads the helper takes the envs while `during` runs; when it is slow the
    # helper steps them all, and when it raises, the step waits for the helper first.
    actions = np.random.default_rng(6).uniform(-1, 1, size=(6, 4, 6))
    plain = RobotBatch(shipped("vanilla"), num_envs=4, seed=1, physics_threads=1)
    slow = RobotBatch(shipped("vanilla"), num_envs=4, seed=1, physics_threads=2)
    plain.reset(), slow.reset()
    for a in actions:
        expected = plain.step(a)[0].obs
        np.testing.assert_array_equal(slow.step(a, during=lambda: time.sleep(0.02))[0].obs, expected)

    def fail():
        raise RuntimeError("bookkeeping failed")

    times = [d.time for d, *_ in slow._envs]
    with pytest.raises(RuntimeError, match="bookkeeping failed"):
        slow.step(actions[0], during=fail)
    stepped = [d.time for d, *_ in slow._envs]
    assert all(after > before for after, before in zip(stepped, times))
    assert len(set(stepped)) == 1  # each env stepped once, none twice


def test_flip_ground_truth_on_its_back_not_when_standing():
    b = RobotBatch(shipped("vanilla"), num_envs=2, seed=0)
    b.reset()
    upside_down(b, 1)
    out, _ = run(b, 30)
    assert out.flipped.tolist() == [False, True]
    assert abs(out.pitch[1]) > 2.5 and abs(out.pitch[0]) < 0.5


def test_time_limit_truncates_and_autoresets_with_final_obs():
    b = RobotBatch(shipped("vanilla"), num_envs=3, seed=0, max_episode_steps=5)
    b.reset()
    for _ in range(4):
        out, ended = b.step(np.full((3, 6), 0.3))
        assert not out.truncated.any() and not ended
    out, ended = b.step(np.full((3, 6), 0.3))
    assert out.truncated.all() and not out.terminated.any()
    assert [e.length for e in ended] == [5, 5, 5] and [e.env for e in ended] == [0, 1, 2]
    assert not np.allclose(out.obs, out.final_obs)  # fresh episodes start at a reset state
    assert np.all(np.abs(out.obs[:, :8]) <= 0.1 + 1e-12)  # qpos[1:] of a reset: init + U(-0.1, 0.1)
    assert b.env_steps == 15


def test_terminate_on_flip_ends_the_episode_and_counts_flip_steps():
    b = RobotBatch(shipped("vanilla"), num_envs=2, seed=0, flip=FlipOptions(terminate_on_flip=True))
    b.reset()
    upside_down(b, 0)
    out, ended = run(b, 30)
    flipped_episodes = [e for e in ended if e.env == 0]
    assert flipped_episodes and flipped_episodes[0].terminated and flipped_episodes[0].flip_steps == 1
    assert not any(e.env == 1 for e in ended)


def test_counter_measures_are_separate_reward_parts_and_unshaped_is_recoverable():
    plain = RobotBatch(shipped("vanilla"), num_envs=2, seed=0)
    shaped = RobotBatch(
        shipped("vanilla"),
        num_envs=2,
        seed=0,
        flip=FlipOptions(head_contact_penalty=100.0, head_height_bonus=2.0),
    )
    for b in (plain, shaped):
        b.reset()
        upside_down(b, 1)
    (p, _), (s, _) = run(plain, 40), run(shaped, 40)
    np.testing.assert_array_equal(s.obs, p.obs)  # shaping changes rewards, never physics
    np.testing.assert_array_equal(s.unshaped_reward, p.reward)
    head_z = np.array([shaped.data(i).geom_xpos[shaped.model.geom("head").id, 2] for i in range(2)])
    np.testing.assert_allclose(s.reward_parts[:, HEAD_HEIGHT], 2.0 * head_z)
    assert s.reward_parts[1, HEAD_CONTACT] in (0.0, -100.0)
    np.testing.assert_allclose(s.reward, s.reward_parts.sum(axis=1))
    assert not p.reward_parts[:, [HEAD_CONTACT, HEAD_HEIGHT]].any()


def test_head_contact_penalty_applies_when_the_head_is_down():
    b = RobotBatch(shipped("vanilla"), num_envs=1, seed=0, flip=FlipOptions(head_contact_penalty=50.0))
    b.reset()
    upside_down(b, 0)  # it rolls, and its head hits the floor on some steps
    penalties = [b.step(np.zeros((1, 6)))[0].reward_parts[0, HEAD_CONTACT] for _ in range(30)]
    assert -50.0 in penalties and set(penalties) <= {0.0, -50.0}


@pytest.mark.parametrize(
    "actions,match",
    [
        (np.zeros((2, 6)), "shape"),
        (np.zeros((3, 5)), "shape"),
        (np.full((3, 6), np.nan), "NaN or Inf"),
        (np.full((3, 6), np.inf), "NaN or Inf"),
    ],
)
def test_bad_actions_are_refused_before_any_physics(actions, match):
    b = RobotBatch(shipped("vanilla"), num_envs=3, seed=0)
    first, _ = b.reset()
    with pytest.raises(MalformedRecord, match=match):
        b.step(actions)
    assert b.env_steps == 0
    out, _ = b.step(np.zeros((3, 6)))  # still steps normally afterwards
    assert out.step_id == first.step_id + 1


def test_switch_after_step_cuts_every_episode_and_starts_the_new_body():
    b = RobotBatch(shipped("vanilla"), num_envs=2, seed=0)
    b.reset()
    run(b, 3)
    out, ended = b.step(np.zeros((2, 6)), switch_to=shipped("bigleg"))
    assert out.task == "bigleg" and out.truncated.all()
    assert [(e.task, e.length, e.terminated) for e in ended] == [("vanilla", 4, False)] * 2
    assert b.model.geom("bshin").size[1] == pytest.approx(0.1875)


def test_a_batch_carries_its_transition_action_and_the_env_step_count():
    b = RobotBatch(shipped("vanilla"), num_envs=3, seed=0)
    reset, _ = b.reset()
    assert reset.env_steps == 0 and not reset.action.any() and reset.action_names == b.action_names
    actions = np.random.default_rng(0).uniform(-1, 1, size=(3, 6)).astype(np.float32)
    first, _ = b.step(actions)
    actions[:] = 0.0  # the batch keeps its own copy
    second, _ = b.step(actions)
    assert (first.env_steps, second.env_steps) == (3, 6)
    assert first.action.dtype == np.float64 and first.action.any() and not second.action.any()


@pytest.mark.parametrize("robot", ["hopper", "walker2d", "ant"])
def test_every_robot_steps_on_exactly_from_its_saved_state(robot):
    """Mid-episode, after terminations: a fresh batch loaded with the state gives the same
    batches (for Ant also the contact forces and torso x Gymnasium reads from the last step)."""
    rng = np.random.default_rng(5)
    first = RobotBatch(shipped("vanilla", robot), num_envs=3, seed=7)
    first.reset()
    actions = rng.uniform(-1, 1, size=(60, 3, first.act_dim))
    ended = []
    for a in actions[:40]:
        ended += first.step(a)[1]
    copy = RobotBatch(shipped("vanilla", robot), num_envs=3, seed=99)
    copy.load_state_dict(first.state_dict(), shipped("vanilla", robot))
    for a in actions[40:]:
        ours, ours_ended = first.step(a)
        theirs, theirs_ended = copy.step(a)
        np.testing.assert_array_equal(theirs.obs, ours.obs)
        np.testing.assert_array_equal(theirs.reward_parts, ours.reward_parts)
        assert theirs_ended == ours_ended
    if robot != "ant":
        assert any(e.terminated for e in ended)  # random actions fall within 40 steps


def test_the_head_counter_measures_are_refused_for_a_robot_without_a_head():
    with pytest.raises(ValueError, match="need a head; hopper has none"):
        RobotBatch(shipped("vanilla", "hopper"), flip=FlipOptions(head_contact_penalty=1.0))
