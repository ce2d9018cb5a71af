from dpa_learner.metrics_log import MetricsFollower, MetricsLog


def test_follower_takes_whole_lines_only_and_each_once(tmp_path):
    path = tmp_path / "metrics.jsonl"
    follower = MetricsFollower(path)
    assert follower.new_rows() == []  # not written yet
    log = MetricsLog(path)
    log.write({"update": 1})
    log.write({"update": 2})
    assert follower.new_rows() == [{"update": 1}, {"update": 2}]
    with open(path, "a") as f:
        f.write('{"update": 3, "los')  # a writer caught mid-line
    assert follower.new_rows() == []
    with open(path, "a") as f:
        f.write('s": 0.5}\n')
    assert follower.new_rows() == [{"update": 3, "loss": 0.5}]
    log.close()
