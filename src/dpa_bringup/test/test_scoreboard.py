"""The detectors' scoreboard: its scoring arithmetic, its streams, and `dpa detect-eval`."""

import json

import pytest
import torch

from dpa_bringup.cli import main as dpa
from dpa_bringup.scoreboard.evaluate import detector_factories
from dpa_bringup.scoreboard.ground_truth import TrueFlip
from dpa_bringup.scoreboard.scoring import score_changes, score_flips
from dpa_detector.config import METHODS
from dpa_msgs_py.records import FLIP, RECOVERY, FlipEvent


def main(argv: list[str]) -> int:
    return dpa(["detect-eval", *argv])


def flip(kind, env, step):
    return FlipEvent(kind, env, env_steps=16 * step, step_id=step, pitch=3.0, steps=10, task="vanilla")


def test_change_scoring_arithmetic_is_exact():
    switches = [100, 200, 300]
    events = [50, 120, 130, 260, 310, 390]
    s = score_changes(events, switches, env_steps=400, max_delay=50)
    # 120 detects 100 (delay 20), 130 is a second event; 200 has nothing within 50 (260 is late);
    # 310 detects 300 (delay 10); 50 comes before any switch; 390 is past 300's window.
    assert s.delays == [20, 10]
    assert s.false_alarms == 4
    summary = s.summary()
    assert summary["recall"] == pytest.approx(2 / 3)
    assert summary["false_alarms_per_1m"] == pytest.approx(4 / 400 * 1e6)
    assert summary["median_delay"] == 15
    assert summary["max_delay"] == 20


def test_a_switch_window_ends_at_the_next_switch_and_excludes_the_switch_batch_itself():
    s = score_changes([100, 125], [100, 120], env_steps=1000, max_delay=50)
    # 100 is the switch batch itself (not after it); 125 comes after the second switch.
    assert s.delays == [5] and s.false_alarms == 1
    assert s.summary()["recall"] == 0.5
    nothing = score_changes([], [100], env_steps=1000, max_delay=50).summary()
    assert (
        nothing["recall"] == 0.0 and nothing["median_delay"] is None and nothing["false_alarms_per_1m"] == 0.0
    )


def test_pooling_adds_counts():
    a = score_changes([110], [100], env_steps=500, max_delay=50)
    b = score_changes([5, 260], [200], env_steps=500, max_delay=100)
    total = a.add(b).summary()
    assert (total["detected"], total["switches"], total["false_alarms"]) == (2, 2, 1)
    assert total["false_alarms_per_1m"] == pytest.approx(1e6 / 1000) and total["max_delay"] == 60


def test_flip_scoring_matches_per_env_with_tolerance_and_ignores_blips():
    truth = [
        TrueFlip(0, 100, 200, recovered=True),
        TrueFlip(1, 100, 150, recovered=False),
        TrueFlip(2, 500, 600, recovered=True),
    ]
    blips = [TrueFlip(3, 50, 55, recovered=True)]
    events = [
        flip(FLIP, 0, 109),
        flip(FLIP, 0, 150),  # a match, then a duplicate (false)
        flip(FLIP, 1, 95),  # within the tolerance before the start
        flip(FLIP, 2, 300),  # env 2's flip is later: false
        flip(FLIP, 3, 60),  # on a blip: not judged
        flip(RECOVERY, 0, 205),
        flip(RECOVERY, 1, 160),  # env 1 ended with its episode: false
    ]
    s = score_flips(events, truth, recover_steps=5, ignore=blips).summary()
    assert (s["flip_events"], s["true_flips"]) == (4, 3)
    assert s["precision"] == pytest.approx(2 / 4) and s["recall"] == pytest.approx(2 / 3)
    assert s["median_delay_steps"] == 2  # delays 9 and -5
    assert s["recovery_precision"] == pytest.approx(1 / 2) and s["recovery_recall"] == pytest.approx(1 / 2)


TINY = [
    "--switch-every",
    "1600",
    "--switches",
    "2",
    "--num-envs",
    "4",
    "--flip-steps",
    "150",
    "--methods",
    "reward,state_gmm",
]


def test_a_tiny_real_run_prints_a_table_then_the_json_line(capsys):
    assert main(TINY) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert any(line.startswith("stream") and "recall" in line for line in lines)  # the table's header
    result = json.loads(lines[-1])
    assert result["bench"] == "detect" and result["env_steps"] == 3 * 1600 and result["switches"] == 2
    assert set(result["methods"]) == {"reward", "state_gmm"}
    for row in result["methods"].values():
        assert {"recall", "false_alarms_per_1m", "median_delay", "max_delay"} <= set(row)
        assert row["switches"] == 2
    assert {"precision", "recall"} <= set(result["flip"]) and result["flip"]["true_flips"] > 0
    assert result["flip_stream_env_steps"] == 4 * 150


def without_timings(value):
    if isinstance(value, dict):
        return {k: without_timings(v) for k, v in value.items() if k not in ("ms_per_batch", "wall_s")}
    return value


def test_same_seed_same_numbers(capsys):
    def numbers(seed):
        assert main([*TINY, "--quiet", "--seed", str(seed)]) == 0
        out = capsys.readouterr().out.strip().splitlines()
        assert len(out) == 1  # --quiet: the JSON line only
        return without_timings(json.loads(out[0]))

    first = numbers(3)
    assert numbers(3) == first
    assert numbers(4)["flip"] != first["flip"]


def test_bad_arguments_are_refused(capsys, tmp_path):
    assert main(["--switch-every", "1000", "--num-envs", "16"]) == 2  # not a multiple of the batch
    assert "must be a multiple of num_envs" in capsys.readouterr().err
    assert main(["--methods", "reward,psychic"]) == 2
    assert "unknown methods ['psychic']" in capsys.readouterr().err
    assert main(["--anchors", str(tmp_path / "nowhere")]) == 2
    assert "not an anchor store" in capsys.readouterr().err
    empty = tmp_path / "store"
    empty.mkdir()
    (empty / "index.json").write_text(
        json.dumps({"version": 1, "next_number": 0, "pinned": None, "anchors": []})
    )
    assert main([*TINY, "--anchors", str(empty)]) == 2
    assert "holds no anchors" in capsys.readouterr().err


def test_detectors_are_configured_from_the_detector_config():
    from dpa_detector.config import DetectorConfig

    config = DetectorConfig()
    config.reward.cusum_h = 3.5
    makers = detector_factories(list(METHODS), config)
    assert list(makers) == list(METHODS) and makers["dynamics"]().method == "dynamics"
    assert makers["reward"]().config.cusum_h == 3.5
    assert makers["reward"]() is not makers["reward"]()  # a fresh detector per stream


@pytest.mark.slow  # trains
def test_the_learning_stream_trains_its_actor_on_what_it_acts_in(tmp_path):
    from dpa_bringup.scoreboard.streams import fresh_learner, switch_stream

    learner = fresh_learner(0, 4, 1600, tmp_path)
    before = {k: v.clone() for k, v in learner.ppo.policy.state_dict().items()}
    batches = list(switch_stream(learner.on_batch, 0, 4, 800, 1))
    assert batches[-1].env_steps == 1600 and learner.updates == 1600 // (4 * 128)
    after = learner.ppo.policy.state_dict()
    assert any(not torch.equal(before[k], after[k]) for k in before)


@pytest.mark.slow  # trains
def test_learning_adds_a_scored_stream(capsys):
    assert main([*TINY, "--learning", "--flip-steps", "0"]) == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert set(result["streams"]) == {"random", "learning"}
    assert result["env_steps"] == 2 * 3 * 1600 and result["switches"] == 4
