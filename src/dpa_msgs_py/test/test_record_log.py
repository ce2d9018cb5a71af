import json

from dpa_msgs_py.record_log import MetricsFollower, MetricsLog, read_metrics
from dpa_msgs_py.records import PPOStats, UpdateStats


def stats(update: int, **values) -> UpdateStats:
    return UpdateStats(**(vars(PPOStats.skipped()) | {"update": update} | values))


def test_follower_takes_whole_lines_only_and_each_once(tmp_path):
    path = tmp_path / "metrics.jsonl"
    follower = MetricsFollower(path)
    assert follower.new_rows() == []  # not written yet
    log = MetricsLog(path)
    log.write(stats(1))
    log.write(stats(2, task="bigleg", policy_loss=0.25))
    assert follower.new_rows() == [stats(1), stats(2, task="bigleg", policy_loss=0.25)]
    line = json.dumps(stats(3, value_loss=0.5).as_row())
    with open(path, "a") as f:
        f.write(line[:20])  # a writer caught mid-line
    assert follower.new_rows() == []
    with open(path, "a") as f:
        f.write(line[20:] + "\n")
    assert follower.new_rows() == [stats(3, value_loss=0.5)]
    log.close()
    assert [s.update for s in read_metrics(path)] == [1, 2, 3]


def test_rows_are_strict_json_what_is_not_finite_is_null(tmp_path):
    path = tmp_path / "metrics.jsonl"
    log = MetricsLog(path)
    log.write(stats(1, policy_loss=float("nan"), episode_return_mean=float("inf")))
    log.close()
    row = json.loads(path.read_text(), parse_constant=lambda c: (_ for _ in ()).throw(ValueError(c)))
    assert row["policy_loss"] is None and row["episode_return_mean"] is None and row["update"] == 1
