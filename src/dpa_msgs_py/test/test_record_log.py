import json
import re

import pytest

from dpa_msgs_py.record_log import MetricsFollower, MetricsLog, RecordLogError, last_rows, read_metrics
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


def test_last_rows_reads_only_the_end_and_passes_over_what_is_not_a_whole_row(tmp_path):
    path = tmp_path / "metrics.jsonl"
    assert last_rows(path) == []  # not written yet
    log = MetricsLog(path)
    for update in range(1, 101):
        log.write(stats(update))
    log.close()
    size = len(json.dumps(stats(100).as_row())) + 1
    tail = last_rows(path, max_bytes=int(3.5 * size))  # 3 whole rows and a cut one
    assert [s.update for s in tail] == [98, 99, 100]
    assert [s.update for s in last_rows(path)] == list(range(1, 101))  # the file is smaller
    with open(path, "a") as f:
        newer = stats(102).as_row() | {"no_such_field": 1}  # a newer writer's row
        f.write(f'not json\n[1, 2]\n{{"update": 101}}\n{json.dumps(newer)}\n')
        f.write(json.dumps(stats(103).as_row())[:30])  # a writer caught mid-line
    # lines that are not a whole record passed over; a row with a field this code does not know read
    assert [s.update for s in last_rows(path)][-2:] == [100, 102]


@pytest.mark.parametrize(
    "line", ['{"update": 3', "[1, 2]", '{"update": 3}'], ids=["cut-json", "not-an-object", "missing-fields"]
)
def test_a_whole_line_that_is_not_a_record_names_its_file_and_line(tmp_path, line):
    path = tmp_path / "metrics.jsonl"
    log = MetricsLog(path)
    log.write(stats(1))
    log.close()
    follower = MetricsFollower(path)
    assert [s.update for s in follower.new_rows()] == [1]
    with open(path, "a") as f:
        f.write(json.dumps(stats(2).as_row()) + "\n" + line + "\n")
    with pytest.raises(RecordLogError, match=re.escape(f"{path} line 3 is not a record (UpdateStats: ")):
        follower.new_rows()
    with pytest.raises(RecordLogError, match="line 3"):
        read_metrics(path)


def test_a_policy_scored_again_takes_the_place_of_its_earlier_scores(tmp_path):
    """An evaluator started again scores the latched policy once more; a learner resumed from
    before its kill publishes index 1 anew (another policy): the latest rows count, in order."""
    from dpa_msgs_py.record_log import read_evaluations
    from dpa_msgs_py.records import EvalResult

    def scored(index: int, task: str, ret: float) -> EvalResult:
        return EvalResult(index, 100 * index, index, "vanilla", task, True, 5, ret, 1.0, ret, ret, ret, 0.0)

    log = MetricsLog(tmp_path / "eval.jsonl")
    for row in (
        scored(0, "vanilla", 1.0), scored(0, "bigleg", 2.0), scored(1, "vanilla", 3.0),  # killed here
        scored(1, "vanilla", 5.0), scored(1, "bigleg", 6.0),
        scored(2, "vanilla", 7.0), scored(2, "bigleg", 8.0),
    ):  # fmt: skip
        log.write(row)
    log.close()
    rows = read_evaluations(tmp_path / "eval.jsonl")
    assert [(r.eval_index, r.task, r.return_mean) for r in rows] == [
        (0, "vanilla", 1.0), (0, "bigleg", 2.0), (1, "vanilla", 5.0), (1, "bigleg", 6.0), (2, "vanilla", 7.0),
        (2, "bigleg", 8.0),
    ]  # fmt: skip
