from pathlib import Path

import numpy as np
import pytest

from dpa_msgs_py.records import ActionBatch, MalformedRecord
from dpa_runtime.state_file import StateFileError
from dpa_sim.config import SimConfig
from dpa_sim.progress_file import read_progress, write_progress
from dpa_sim.sim_session import SimSession, StaleAction

MORPHOLOGIES = str(Path(__file__).resolve().parents[3] / "config" / "morphologies.yaml")
THREE = ["vanilla", "bigleg", "bigfoot"]


def session(**kw) -> SimSession:
    return SimSession(SimConfig(num_envs=2, **kw))


def three_bodies(**kw) -> SimSession:
    """A sim of the three bodies of experiment F (bigfoot is in config/morphologies.yaml)."""
    return session(tasks=THREE, morphology_file=MORPHOLOGIES, **kw)


def switches(s: SimSession, batches: int) -> list[tuple[int, str]]:
    """(env-steps, new task) of every task switch in the next `batches` batches."""
    out = []
    for _ in range(batches):
        step = s.step(np.zeros((2, 6)))
        if step.task_changed:
            assert step.batch.truncated.all() and step.batch.task == s.task
            out.append((s.env_steps, s.task))
    return out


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


def test_three_tasks_with_switch_every_run_in_turn_from_the_initial_one_and_again():
    s = three_bodies(switch_every=6, initial_task="bigleg")
    assert s.task == "bigleg"
    assert switches(s, 15) == [
        (6, "bigfoot"),
        (12, "vanilla"),
        (18, "bigleg"),
        (24, "bigfoot"),
        (30, "vanilla"),
    ]


def test_explicit_blocks_run_in_order_then_again_from_the_first_on_their_own_env_steps():
    """bigleg 4, vanilla 6, bigfoot 3: a cycle of 13 env-steps. With 2 envs a batch ends on an
    even env-step, so a block that ends on an odd one switches at the next batch; the blocks
    after it still start where the schedule says (17, 23, 26, ...), nothing drifts."""
    s = three_bodies(blocks=["bigleg:4", "vanilla:6", "bigfoot:3"], initial_task="bigleg")
    assert s.task == "bigleg" and s.next_switch == 4
    assert switches(s, 19) == [  # 38 env-steps
        (4, "vanilla"),
        (10, "bigfoot"),
        (14, "bigleg"),  # block 3 starts at 13
        (18, "vanilla"),  # block 4 at 17
        (24, "bigfoot"),  # block 5 at 23
        (26, "bigleg"),
        (30, "vanilla"),
        (36, "bigfoot"),
    ]
    assert s.block == 8 and s.next_switch == 39


@pytest.mark.parametrize("how", ["state_dict", "progress", "progress without its block"])
def test_a_restored_three_task_sim_switches_where_the_original_does(how):
    """Saved in block 3 (vanilla again, the second cycle of vanilla 6, bigleg 2, bigfoot 4):
    the restored sim keeps the block, so its next switches are the original's, tasks and
    env-steps. A progress file written before the sim kept its block finds it by env-steps."""
    kw = {"blocks": ["vanilla:6", "bigleg:2", "bigfoot:4"], "initial_task": "vanilla"}
    s = three_bodies(**kw)
    assert switches(s, 8) == [(6, "bigleg"), (8, "bigfoot"), (12, "vanilla")]
    assert (s.env_steps, s.task, s.block, s.next_switch) == (16, "vanilla", 3, 18)
    copy = three_bodies(**kw)
    if how == "state_dict":
        copy.load_state_dict(s.state_dict())
    else:
        progress = s.progress()
        if how == "progress without its block":
            del progress["block"]
        copy.resume_progress(progress)
    assert (copy.env_steps, copy.task, copy.block, copy.next_switch) == (16, "vanilla", 3, 18)
    expected = [(18, "bigleg"), (20, "bigfoot"), (24, "vanilla"), (30, "bigleg"), (32, "bigfoot")]
    assert switches(copy, 8) == switches(s, 8) == expected


def test_the_progress_file_holds_the_block_and_takes_one_written_before_it(tmp_path):
    s = three_bodies(blocks=["vanilla:6", "bigleg:2", "bigfoot:4"])
    switches(s, 4)
    path = tmp_path / "sim_progress.json"
    write_progress(path, s.progress())
    assert read_progress(path) == {
        "env_steps": 8,
        "step_id": 4,
        "task": "bigfoot",
        "block": 2,
        "next_switch": 12,
    }
    write_progress(path, {"env_steps": 8, "step_id": 4, "task": "bigfoot", "next_switch": 12})
    resumed = three_bodies(blocks=["vanilla:6", "bigleg:2", "bigfoot:4"])
    resumed.resume_progress(read_progress(path))  # an older file: the block found by its env-steps
    assert (resumed.task, resumed.block, resumed.next_switch) == ("bigfoot", 2, 12)
    write_progress(path, {"env_steps": 8, "task": "bigfoot"})
    with pytest.raises(
        StateFileError, match="is not a sim progress file: JSON without .step_id., .next_switch."
    ):
        read_progress(path)


@pytest.mark.parametrize(
    "blocks,match",
    [
        (["vanilla:6", "bigleg"], "blocks item 'bigleg' is not TASK:ENV_STEPS"),
        (["vanilla:6", "bigleg:1e6"], "blocks item 'bigleg:1e6' is not TASK:ENV_STEPS"),
        (["vanilla:6", "longlegs:5"], "blocks item 'longlegs:5': unknown task 'longlegs'"),
        (["vanilla:6", "bigleg:0"], r"blocks item 'bigleg:0': its length must be > 0"),
        (["vanilla:6", "bigleg:-4"], r"blocks item 'bigleg:-4': its length must be > 0"),
        (["vanilla:6", "vanilla:2", "bigleg:2"], "blocks item 'vanilla:2' follows a block of the same task"),
        (
            ["vanilla:6", "bigleg:2", "vanilla:2"],
            "blocks item 'vanilla:2': the last block's task is the first's",
        ),
        (["vanilla:6"], "fewer than two blocks"),
        (["bigleg:6", "vanilla:2"], "initial_task 'vanilla' is not the first block's task 'bigleg'"),
    ],
)
def test_bad_blocks_are_refused_naming_the_item(blocks, match):
    with pytest.raises(ValueError, match=match):
        SimConfig(tasks=THREE, blocks=blocks).validate()


def test_blocks_and_switch_every_together_are_refused():
    with pytest.raises(ValueError, match="give switch_every or blocks, not both"):
        SimConfig(blocks=["vanilla:6", "bigleg:2"], switch_every=6).validate()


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
