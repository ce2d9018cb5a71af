from dpa_learner.config import AnchorConfig
from dpa_learner.good_policy import IsGoodPolicy


def test_good_only_after_k_episodes_at_or_above_the_tasks_threshold():
    judge = IsGoodPolicy({"vanilla": 100.0, "bigleg": 50.0}, window=3)
    for ret in (200.0, 200.0):
        judge.update("vanilla", ret)
    assert not judge.is_good("vanilla")  # only 2 of 3 episodes seen
    judge.update("vanilla", 200.0)
    assert judge.is_good("vanilla") and judge.mean_return("vanilla") == 200.0
    assert not judge.is_good("bigleg")  # episodes are counted per task


def test_only_the_last_k_returns_count_and_thresholds_differ_per_task():
    judge = IsGoodPolicy({"vanilla": 100.0, "bigleg": 50.0}, window=2)
    for ret in (1000.0, 90.0, 100.0):  # the 1000 drops out of the window
        judge.update("vanilla", ret)
        judge.update("bigleg", ret)
    assert judge.mean_return("vanilla") == 95.0
    assert not judge.is_good("vanilla") and judge.is_good("bigleg")


def test_task_without_threshold_is_never_good_and_config_gives_thresholds():
    judge = IsGoodPolicy({"vanilla": 10.0}, window=1)
    judge.update("other", 1e9)
    judge.update("vanilla", 10.0)
    assert not judge.is_good("other") and judge.is_good("vanilla")


def test_tasks_without_a_threshold_of_their_own_use_the_default_tau():
    judge = IsGoodPolicy.from_config(
        AnchorConfig(tasks=["vanilla"], tau=[10.0], default_tau=500.0, good_window=1)
    )
    judge.update("task_1", 499.0)
    assert not judge.is_good("task_1")
    judge.update("task_1", 500.0)
    assert judge.is_good("task_1")
