"""The schedule arithmetic the sim, the analysis and the sweeps share."""

import pytest

from dpa_msgs_py.task_schedule import Block, TaskSchedule

THREE = ["vanilla", "bigleg", "bigfoot"]


def test_switch_every_takes_the_tasks_in_turn_from_the_initial_one():
    s = TaskSchedule.of(THREE, "bigleg", switch_every=100)
    assert s.cycle == (Block("bigleg", 100), Block("bigfoot", 100), Block("vanilla", 100)) and not s.explicit
    assert s.blocks_until(350) == [("bigleg", 0), ("bigfoot", 100), ("vanilla", 200), ("bigleg", 300)]
    assert s.blocks_until(300) == [
        ("bigleg", 0),
        ("bigfoot", 100),
        ("vanilla", 200),
    ]  # none starts at the end


def test_explicit_blocks_cycle_and_each_env_step_belongs_to_one_block():
    s = TaskSchedule.of(THREE, "vanilla", blocks=["vanilla:30", "bigfoot:10", "bigleg:20"])
    assert s.explicit and s.period == 60
    assert [s.block_start(k) for k in range(7)] == [0, 30, 40, 60, 90, 100, 120]
    # a block's first env-step is its own, its last the one before the next block's start
    assert [s.block_at(t) for t in (0, 29, 30, 39, 40, 59, 60, 95, 100)] == [0, 0, 1, 1, 2, 2, 3, 4, 5]
    assert [s.task_of(k) for k in range(4)] == ["vanilla", "bigfoot", "bigleg", "vanilla"]
    assert s.next_switch(4) == 100 and s.first_length("bigleg") == 20 and s.first_length("x") is None


def test_no_schedule_is_one_block_of_the_initial_task():
    s = TaskSchedule.of(THREE, "bigfoot")
    assert not s.switches and s.blocks_until(10**6) == [("bigfoot", 0)]
    assert s.block_at(10**6) == 0 and s.next_switch(0) is None and s.task_of(0) == "bigfoot"
    with pytest.raises(ValueError, match="initial_task 'nope' is not one of tasks"):
        TaskSchedule.of(THREE, "nope")
