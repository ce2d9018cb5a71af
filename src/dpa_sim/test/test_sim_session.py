import numpy as np
import pytest

from dpa_msgs_py.records import ActionBatch, MalformedRecord
from dpa_sim.config import SimConfig
from dpa_sim.sim_session import SimSession, StaleAction


def session(**kw) -> SimSession:
    return SimSession(SimConfig(num_envs=2, **kw))


def answer(s: SimSession, actions=None) -> ActionBatch:
    return ActionBatch(s.current.batch.step_id, np.zeros((2, 6)) if actions is None else actions)


def test_lockstep_steps_once_per_answer_and_refuses_stale_ones():
    s = session()
    first = s.current.batch
    assert first.is_reset and first.task == "vanilla"
    out = s.act(answer(s))
    assert out.batch.step_id == first.step_id + 1 and not out.batch.is_reset
    with pytest.raises(StaleAction):
        s.act(ActionBatch(first.step_id, np.zeros((2, 6))))
    assert s.counters.stale_actions == 1 and s.env_steps == 2


@pytest.mark.parametrize("actions", [np.zeros((3, 6)), np.full((2, 6), np.nan)])
def test_bad_actions_are_counted_with_a_reason_and_nothing_moves(actions):
    s = session()
    before = s.current.batch.obs.copy()
    with pytest.raises(MalformedRecord):
        s.act(answer(s, actions))
    assert s.counters.rejected_actions == 1 and s.counters.last_rejection
    assert s.env_steps == 0
    np.testing.assert_array_equal(s.current.batch.obs, before)


def test_schedule_switches_every_k_env_steps_and_back():
    s = session(switch_every=6)
    tasks = []
    for _ in range(9):
        out = s.step(np.zeros((2, 6)))
        tasks.append(out.batch.task)
        if out.task_changed:
            assert out.batch.truncated.all()
    # 2 envs: every 3rd batch crosses a multiple of 6 env-steps
    assert tasks == [
        "vanilla",
        "vanilla",
        "bigleg",
        "bigleg",
        "bigleg",
        "vanilla",
        "vanilla",
        "vanilla",
        "bigleg",
    ]
    assert s.counters.task_switches == 3


def test_set_task_resets_and_reports_what_changed():
    s = session()
    s.step(np.zeros((2, 6)))
    out, message = s.set_task("bigleg")
    assert out.batch.is_reset and out.batch.task == "bigleg" and len(out.episodes) == 2
    assert "vanilla -> bigleg" in message and "2 episodes cut" in message
    again, message = s.set_task("bigleg")
    assert again is None and "already on bigleg" in message
    with pytest.raises(ValueError, match="unknown task 'nope'"):
        s.set_task("nope")


def test_idle_actions_are_seeded():
    a = session(idle_action="random", seed=3).idle_actions()
    b = session(idle_action="random", seed=3).idle_actions()
    np.testing.assert_array_equal(a, b)
    assert not session().idle_actions().any()


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"initial_task": "bigleg", "tasks": ["vanilla"]}, "initial_task"),
        ({"tasks": ["vanilla", "nope"]}, "unknown task"),
        ({"num_envs": 0}, "num_envs"),
        ({"idle_action": "wild"}, "idle_action"),
    ],
)
def test_bad_config_is_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        SimSession(SimConfig(**kw))


def test_a_session_restored_from_its_state_steps_on_exactly():
    """state_dict mid-episode, after a switch: a fresh session loaded with it gives the same
    batches (MuJoCo's integration state, the reset streams, the schedule, the counters)."""
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, size=(40, 2, 6))
    s = session(switch_every=20, max_episode_steps=7, seed=3)
    for a in actions[:15]:
        s.step(a)
    state = s.state_dict()
    copy = session(switch_every=20, max_episode_steps=7, seed=3)
    copy.load_state_dict(state)
    assert copy.task == s.task == "bigleg" and copy.current.batch.step_id == s.current.batch.step_id
    for a in actions[15:]:
        ours, theirs = s.step(a), copy.step(a)
        np.testing.assert_array_equal(theirs.batch.obs, ours.batch.obs)
        np.testing.assert_array_equal(theirs.batch.reward, ours.batch.reward)
        assert theirs.batch.task == ours.batch.task and len(theirs.episodes) == len(ours.episodes)
    with pytest.raises(ValueError, match="envs"):
        SimSession(SimConfig(num_envs=3)).load_state_dict(state)
