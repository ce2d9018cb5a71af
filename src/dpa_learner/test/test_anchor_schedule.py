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
    with pytest.raises(ValueError, match="constant, linear, exponential, step"):
        AnchorSchedule("cosine", 1.0)


def test_negative_time_is_refused_and_config_builds_a_schedule():
    with pytest.raises(ValueError):
        AnchorSchedule("constant", 1.0)(-1)
    schedule = AnchorSchedule.from_config(AnchorConfig(lam=3.0, schedule="step", horizon=10))
    assert (schedule(9), schedule(10)) == (3.0, 0.0)
