import pytest

from dpa_learner.anchor_schedule import AnchorSchedule
from dpa_learner.config import AnchorConfig


def test_schedule_values():
    constant = AnchorSchedule("constant", 2.0)
    linear = AnchorSchedule("linear", 2.0, horizon=100)
    exponential = AnchorSchedule("exponential", 2.0, half_life=50)
    step = AnchorSchedule("step", 2.0, horizon=100)
    assert [constant(t) for t in (0, 10**9)] == [2.0, 2.0]
    assert [linear(t) for t in (0, 25, 100, 1000)] == [2.0, 1.5, 0.0, 0.0]
    assert [exponential(t) for t in (0, 50, 100)] == pytest.approx([2.0, 1.0, 0.5])
    assert [step(t) for t in (0, 99, 100, 1000)] == [2.0, 2.0, 0.0, 0.0]


def test_unknown_schedule_names_the_known_ones():
    with pytest.raises(ValueError, match="constant, linear, exponential, step, kl_target"):
        AnchorSchedule("cosine", 1.0)


def test_negative_time_is_refused_and_config_builds_a_schedule():
    with pytest.raises(ValueError):
        AnchorSchedule("constant", 1.0)(-1)
    schedule = AnchorSchedule.from_config(AnchorConfig(lam=3.0, schedule="step", horizon=10))
    assert (schedule(9), schedule(10)) == (3.0, 0.0)


def test_kl_target_is_dual_ascent_on_the_kl_excess_and_restarts_at_a_switch():
    schedule = AnchorSchedule("kl_target", 0.5, kl_target=0.1, kl_step=2.0)
    assert schedule(0) == 0.5
    schedule.observe(0.3)  # 0.2 over the budget: lambda + 2 * 0.2
    assert schedule(10) == pytest.approx(0.9)
    schedule.observe(None)  # an update that measured nothing moves nothing
    assert schedule(20) == pytest.approx(0.9)
    for _ in range(10):
        schedule.observe(0.0)  # well inside the budget: lambda falls, never below 0
    assert schedule(30) == 0.0
    schedule.restart()
    assert schedule(0) == 0.5
    constant = AnchorSchedule("constant", 0.5)
    constant.observe(10.0)  # the fixed weights ignore the KL
    assert constant(0) == 0.5


def test_kl_target_needs_a_positive_budget_and_step():
    for bad in ({"kl_target": 0.0}, {"kl_step": -1.0}):
        with pytest.raises(ValueError, match="kl_target > 0, kl_step > 0"):
            AnchorSchedule("kl_target", 1.0, **bad)
    with pytest.raises(ValueError, match="kl_target and kl_step"):
        AnchorConfig(schedule="kl_target", kl_target=0.0).validate()
