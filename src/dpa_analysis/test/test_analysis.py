"""The analysis library on real rosbag2 MCAP bags with a known synthetic history.

The history (both runs): 2 envs, episodes of 100 steps, so a batch of two episodes ends every
200 env-steps; 5 task blocks of 2000 env-steps, vanilla / bigleg / vanilla / bigleg / vanilla,
switch points 2000, 4000, 6000, 8000. In block b, batch j (1..10), env e, the unshaped return
is BASE[b] + SLOPE[b] * j + e, so with W = 4 (two batches) a block's first-W mean is
BASE + 1.5 SLOPE + 0.5 and its last-W mean BASE + 9.5 SLOPE + 0.5 -- except block 1, whose last
batch is cut short by the switch (half length, return -999): its last-W mean is over batches 8
and 9, BASE + 8.5 SLOPE + 0.5. Run B adds 10 to every return.

Run A is a recording folder written by the recorder's SplitBagWriter (several splits, plus an
unfinished last split without metadata.yaml, as a SIGKILL leaves it); run B one bag folder
written with rosbags' Writer, as `ros2 bag record` would leave it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil

import numpy as np
import pytest
from matplotlib.image import imread
from rclpy.serialization import serialize_message
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore
from std_msgs.msg import String

from dpa_analysis import NotABag, analyse_bags, write_report
from dpa_analysis.bag_reading import read_run
from dpa_analysis.continual_metrics import evaluate_run
from dpa_analysis.metrics import score_detection
from dpa_msgs_py import contract
from dpa_msgs_py.event_codec import (
    UPDATE_STATS_EVENT,
    encode_events,
    episode_event,
    eval_result_event,
    flip_event,
    task_change_event,
    update_stats_event,
)
from dpa_msgs_py.records import (
    EpisodeSummary,
    EvalResult,
    Event,
    FlipEvent,
    PPOStats,
    TaskChange,
    UpdateStats,
)
from dpa_recorder.bag_writer import SplitBagWriter, bag_qos  # the recorder's split format (a test dependency)

T0 = 1_700_000_000 * 10**9
TASKS = ["vanilla", "bigleg", "vanilla", "bigleg", "vanilla"]
BASE = [0, 0, 600, 300, 700]
SLOPE = [100, 50, 40, 20, 30]
NUM_ENVS, LENGTH, BLOCK_STEPS, BATCHES = 2, 100, 2000, 10
WINDOW = 4
CUT_BATCH = (1, 10)  # block 1's last batch: half-length episodes cut by the switch, left out of returns
DIAG, STRING = "diagnostic_msgs/msg/DiagnosticArray", "std_msgs/msg/String"
TOPICS = [
    (contract.TASK, STRING),
    (contract.EPISODE, DIAG),
    (contract.TASK_CHANGE, DIAG),
    (contract.FLIP, DIAG),
    (contract.LEARNER_STATS, DIAG),
    (contract.EVAL, DIAG),
]
# Evaluations at 1000, 2000, ..., 10000 env-steps (block k owns s_k < t <= s_(k+1)):
# block          0         1         2         3         4
P_VANILLA = [100, 200, 150, 120, 300, 400, 350, 380, 500, 600]
P_BIGLEG = [10, 20, 80, 90, 70, 60, 200, 250, 240, 230]


def stamp(env_steps: int, order: int = 0) -> int:
    """Receive time of a message about env-step `env_steps` (1 us per env-step)."""
    return T0 + env_steps * 1000 + order


def diag(events: list[Event]) -> bytes:
    return serialize_message(encode_events(events, "test"))


def history(
    offset: float,
    flipped: set[tuple[int, int, int]],
    changes: list[tuple[str, int]],
    flips: list[tuple[str, int, int]],
    malformed: bool,
) -> list[tuple[str, int, bytes]]:
    """[(topic, receive ns, CDR bytes)] of one run, in time order."""
    msgs = []
    for b, task in enumerate(TASKS):
        msgs.append((contract.TASK.name, stamp(b * BLOCK_STEPS, 0), serialize_message(String(data=task))))
        for j in range(1, BATCHES + 1):
            env_steps = b * BLOCK_STEPS + j * LENGTH * NUM_ENVS
            cut = (b, j) == CUT_BATCH
            events = [
                episode_event(
                    EpisodeSummary(
                        env=e,
                        task=task,
                        episode_return=0.0,
                        unshaped_return=(-999.0 if cut else BASE[b] + SLOPE[b] * j + e) + offset,
                        length=LENGTH // 2 if cut else LENGTH,
                        flip_steps=5 if (b, j, e) in flipped else 0,
                        terminated=False,
                        env_steps=env_steps,
                    )
                )
                for e in range(NUM_ENVS)
            ]
            if malformed and (b, j) == (1, 5):  # an episode status without its unshaped return
                bad = episode_event(EpisodeSummary(0, task, 1.0, 1.0, LENGTH, 0, False, env_steps))
                del bad.values["unshaped_return"]
                events.append(bad)
            msgs.append((contract.EPISODE.name, stamp(env_steps, 1), diag(events)))
    for k, env_steps in enumerate(range(1000, 10_001, 1000), start=1):
        stats = UpdateStats(
            **vars(dataclasses.replace(PPOStats.skipped(), kl_anchor=env_steps / 1000)),
            update=k,
            env_steps=env_steps,
            task=TASKS[(env_steps - 1) // BLOCK_STEPS],
            episode_return_mean=1.0,
            anchor_lambda=0.1 * k,
            env_steps_per_s=1000.0 + k,
            anchors="a1,a2",
        )
        msgs.append((contract.LEARNER_STATS.name, stamp(env_steps, 2), diag([update_stats_event(stats)])))
    for k, env_steps in enumerate(range(1000, 10_001, 1000)):
        trained = TASKS[(env_steps - 1) // BLOCK_STEPS]
        results = [
            EvalResult(
                k, env_steps, k, trained, task, True, 8, p + offset, 5.0, p - 9, p + 9, p + offset, 0.125
            )
            for task, p in (("vanilla", P_VANILLA[k]), ("bigleg", P_BIGLEG[k]))
        ]
        results.append(
            dataclasses.replace(results[0], deterministic=False, unshaped_return_mean=-1e6)
        )  # ignored
        msgs.append((contract.EVAL.name, stamp(env_steps, 5), diag([eval_result_event(r) for r in results])))
    if malformed:
        bad = update_stats_event(UpdateStats(**vars(PPOStats.skipped()), env_steps=5500, task="bigleg"))
        bad.values["env_steps"] = "abc"
        msgs.append((contract.LEARNER_STATS.name, stamp(5500, 2), diag([bad])))
        msgs.append((contract.LEARNER_STATS.name, stamp(5501, 2), diag([Event(UPDATE_STATS_EVENT, "?", {})])))
        msgs.append((contract.FLIP.name, stamp(5600, 4), diag([Event("wobble", "?", {"env": "0"})])))
    for method, env_steps in changes:
        change = TaskChange(method, env_steps, env_steps // NUM_ENVS, "task_0", "task_1", 12.5, 5.0)
        msgs.append((contract.TASK_CHANGE.name, stamp(env_steps, 3), diag([task_change_event(change)])))
    for kind, env, env_steps in flips:
        task = TASKS[(env_steps - 1) // BLOCK_STEPS]
        event = flip_event(FlipEvent(kind, env, env_steps, env_steps // NUM_ENVS, 1.7, 8, task))
        msgs.append((contract.FLIP.name, stamp(env_steps, 4), diag([event])))
    return sorted(msgs, key=lambda m: m[1])


RUN_A = dict(
    offset=0.0,
    malformed=True,
    flipped={(1, 2, 0), (1, 3, 1), (3, 1, 1)},
    # dynamics: a false alarm in block 0, then each switch after 200, 400, 600, 1000 env-steps;
    # reward: switch 1 after 1800, a second event in that window (false alarm), switch 4 after 200
    changes=[
        ("dynamics", 1000),
        ("dynamics", 2200),
        ("dynamics", 4400),
        ("dynamics", 6600),
        ("dynamics", 9000),
        ("reward", 3800),
        ("reward", 3900),
        ("reward", 8200),
    ],
    flips=[("flip", 0, 2300), ("flip", 1, 2500), ("recovery", 0, 2700), ("flip", 1, 6300)],
)
RUN_B = dict(
    offset=10.0,
    malformed=False,
    flipped=set(),
    changes=[("dynamics", s + 400) for s in (2000, 4000, 6000, 8000)],
    flips=[],
)


def write_recording(path, msgs) -> None:
    """Run A as the recorder writes it, then an unfinished split as a SIGKILL leaves it."""
    writer = SplitBagWriter(path, split_bytes=8000)
    for topic, msgtype in TOPICS:
        writer.add_topic(topic.name, msgtype, [bag_qos(topic.qos)])
    writer.add_topic("/scan_of_something_else", STRING, [bag_qos(contract.TASK.qos)])
    for topic, ns, data in msgs:
        writer.write(topic, data, ns)
    writer.write("/scan_of_something_else", serialize_message(String(data="ignored")), stamp(10_000, 5))
    writer.close()
    # Episodes that would change block 4 if they were read; this split is never closed.
    junk = [
        episode_event(EpisodeSummary(e, "vanilla", 9e4, 9e4, LENGTH, 0, False, 10_200))
        for e in range(NUM_ENVS)
    ]
    writer.write(contract.EPISODE.name, diag(junk), stamp(10_200, 1))
    assert writer.current_path is not None and not (writer.current_path / "metadata.yaml").exists()


def write_bag(path, msgs) -> None:
    """Run B as one rosbag2 bag folder (version 9, MCAP)."""
    typestore = get_typestore(Stores.ROS2_JAZZY)
    with Writer(path, version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        conns = {t.name: writer.add_connection(t.name, msgtype, typestore=typestore) for t, msgtype in TOPICS}
        for topic, ns, data in msgs:
            writer.write(conns[topic], ns, data)


@pytest.fixture(scope="module")
def bags(tmp_path_factory):
    root = tmp_path_factory.mktemp("bags")
    write_recording(root / "run_a", history(**RUN_A))
    write_bag(root / "run_b", history(**RUN_B))
    return root / "run_a", root / "run_b"


@pytest.fixture(scope="module")
def single(bags, tmp_path_factory):
    """Run A analysed with W = 4 and its report written: (the Analysis, the report folder)."""
    out = tmp_path_factory.mktemp("single") / "analysis"
    analysis = analyse_bags([bags[0]], window=WINDOW)
    files = write_report(analysis, out)
    assert files.summary_json == out / "summary.json"
    return analysis, out


def test_the_report_has_the_four_files(single):
    _, out = single
    for name in ("returns.png", "flips.png"):
        image = imread(out / name)
        assert (out / name).stat().st_size > 20_000 and image.shape[0] > 400 and image.shape[1] > 1000
        assert np.std(image[..., :3]) > 0.05  # drawn on, not a blank canvas
    md = (out / "summary.md").read_text()
    assert "## Definitions" in md and "Forgetting" in md and "| 1 | bigleg | 2000 | 4000 | 20 (2) |" in md


def test_blocks_returns_before_and_after_each_switch(single):
    runs = json.loads((single[1] / "summary.json").read_text())["runs"]
    (run,) = runs
    assert (
        run["num_envs"] == 2 and run["episodes"] == 100 and run["switch_points"] == [2000, 4000, 6000, 8000]
    )
    blocks = run["blocks"]
    assert [b["task"] for b in blocks] == TASKS
    assert [(b["start_env_steps"], b["end_env_steps"], b["episodes"]) for b in blocks] == [
        (0, 2000, 20),
        (2000, 4000, 20),
        (4000, 6000, 20),
        (6000, 8000, 20),
        (8000, 10000, 20),
    ]
    assert [b["return_first_mean"] for b in blocks] == [150.5, 75.5, 660.5, 330.5, 745.5]
    assert [b["return_last_mean"] for b in blocks] == [950.5, 425.5, 980.5, 490.5, 985.5]
    assert [b["return_mean"] for b in blocks] == pytest.approx([550.5, 250.5, 820.5, 410.5, 865.5])
    assert [b["cut_episodes"] for b in blocks] == [0, 2, 0, 0, 0]
    assert all(b["window_first"] == b["window_last"] == WINDOW for b in blocks)
    # PPO updates at 1000, 2000, ...: two per block; kl_anchor = env_steps / 1000, lambda = 0.1 * update
    assert [b["kl_anchor_mean"] for b in blocks] == pytest.approx([1.5, 3.5, 5.5, 7.5, 9.5])
    assert [b["lambda_mean"] for b in blocks] == pytest.approx([0.15, 0.35, 0.55, 0.75, 0.95])
    assert run["ppo_updates"] == 10 and run["env_steps_per_s_median"] == pytest.approx(1005.5)


def test_forgetting_per_return_and_per_task(single):
    (run,) = json.loads((single[1] / "summary.json").read_text())["runs"]
    assert [
        (f["task"], f["block"], f["previous_block"], f["before"], f["after"], f["forgetting"])
        for f in run["forgetting"]
    ] == [
        ("vanilla", 2, 0, 950.5, 660.5, 290.0),
        ("bigleg", 3, 1, 425.5, 330.5, 95.0),
        ("vanilla", 4, 2, 980.5, 745.5, 235.0),
    ]
    assert run["forgetting_per_task"] == {"vanilla": 262.5, "bigleg": 95.0}


def test_detection_recall_delays_and_false_alarms(single):
    (run,) = json.loads((single[1] / "summary.json").read_text())["runs"]
    dyn, rew = run["detection"]["dynamics"], run["detection"]["reward"]
    assert (dyn["recall"], dyn["delays"], dyn["median_delay"], dyn["max_delay"], dyn["false_alarms"]) == (
        1.0,
        [200, 400, 600, 1000],
        500.0,
        1000,
        1,
    )
    assert dyn["false_alarm_env_steps"] == [1000]
    assert (rew["recall"], rew["delays"], rew["median_delay"], rew["max_delay"], rew["false_alarms"]) == (
        0.5,
        [1800, None, None, 200],
        1000.0,
        1800,
        1,
    )
    assert rew["false_alarm_env_steps"] == [3900]


def test_flip_rate(single):
    (run,) = json.loads((single[1] / "summary.json").read_text())["runs"]
    assert run["flips"] == {
        "episodes": 100,
        "flipped_episodes": 3,
        "flipped_share": 0.03,
        "flip_events": 3,
        "recoveries": 1,
        "env_steps": 10000,
        "flips_per_million_steps": 300.0,
    }
    assert [b["flipped_share"] for b in run["blocks"]] == [0.0, 0.1, 0.0, 0.05, 0.0]


def test_unfinished_split_is_skipped_with_a_warning_and_the_others_are_read(bags, single):
    _, out = single
    (run,) = json.loads((out / "summary.json").read_text())["runs"]
    splits = sorted(p for p in bags[0].iterdir() if p.name.startswith("split_"))
    unfinished = [p for p in splits if not (p / "metadata.yaml").exists()]
    assert len(splits) >= 4 and len(unfinished) == 1 and unfinished[0] == splits[-1]
    assert len(run["parts_read"]) == len(splits) - 1
    assert any(unfinished[0].name in w and "metadata.yaml" in w and "skipped" in w for w in run["warnings"])
    assert run["blocks"][-1]["episodes"] == 20 and run["blocks"][-1]["end_env_steps"] == 10000  # no junk
    # /dpa/task: the recorder repeats it at the start of every split; those repeats are dropped
    assert run["task_topic"] == TASKS and run["repeats_dropped"] >= len(splits) - 2


def test_a_split_without_metadata_is_read_when_its_mcap_is_complete_and_skipped_when_truncated(
    bags, tmp_path
):
    splits = sorted(p for p in bags[0].iterdir() if (p / "metadata.yaml").exists())[:3]
    copy = tmp_path / "copy"
    for split in splits:
        shutil.copytree(split, copy / split.name)
    (copy / splits[1].name / "metadata.yaml").unlink()  # killed between footer and metadata
    (copy / splits[2].name / "metadata.yaml").unlink()  # killed while writing: no footer
    (mcap,) = (copy / splits[2].name).glob("*.mcap")
    os.truncate(mcap, mcap.stat().st_size * 2 // 3)
    run = read_run(copy)
    assert run.parts_read == [str(copy / splits[0].name), str(next((copy / splits[1].name).glob("*.mcap")))]
    assert any(splits[1].name in w and "complete: read" in w for w in run.warnings)
    assert any(splits[2].name in w and "incomplete" in w and "skipped" in w for w in run.warnings)
    assert run.episodes == read_run(splits[0]).episodes + read_run(splits[1]).episodes and run.episodes


def test_malformed_statuses_are_counted_not_fatal(single):
    (run,) = json.loads((single[1] / "summary.json").read_text())["runs"]
    assert run["malformed"] == {"/dpa/episode": 1, "/dpa/learner/stats": 2, "/dpa/flip": 1}
    assert any("unshaped_return" in m for m in run["malformed_examples"])
    assert any("'env_steps' is not a valid int" in m for m in run["malformed_examples"])
    assert any("UpdateStats is missing values" in m for m in run["malformed_examples"])
    assert "Malformed (skipped)" in (single[1] / "summary.md").read_text()


def test_two_runs_give_mean_and_spread_across_runs(bags, tmp_path):
    out = tmp_path / "both"
    write_report(analyse_bags(bags, window=WINDOW), out)
    summary = json.loads((out / "summary.json").read_text())
    assert [r["name"] for r in summary["runs"]] == ["run_a", "run_b"]
    b_run = summary["runs"][1]
    assert b_run["parts_read"] == [str(bags[1])] and b_run["malformed"] == {} and b_run["warnings"] == []
    across = summary["across_runs"]
    first = across["blocks"][0]["metrics"]["return_first_mean"]
    assert (first["runs"], first["mean"], first["min"], first["max"]) == (2, 155.5, 150.5, 160.5)
    assert first["std"] == pytest.approx(10 / math.sqrt(2))
    assert [b["task"] for b in across["blocks"]] == TASKS
    # forgetting is a difference of returns: the +10 of run B cancels
    vanilla = across["forgetting_per_task"]["vanilla"]
    assert (vanilla["runs"], vanilla["mean"], vanilla["std"]) == (2, 262.5, 0.0)
    assert across["forgetting_per_task"]["bigleg"]["mean"] == 95.0
    dyn = across["detection"]["dynamics"]
    assert (dyn["recall"]["mean"], dyn["recall"]["std"]) == (1.0, 0.0)
    assert dyn["median_delay"]["mean"] == 450.0 and dyn["median_delay"]["std"] == pytest.approx(
        50 * math.sqrt(2)
    )
    assert (dyn["false_alarms"]["mean"], dyn["false_alarms"]["min"], dyn["false_alarms"]["max"]) == (
        0.5,
        0,
        1,
    )
    assert across["detection"]["reward"]["recall"] == {
        "runs": 1,
        "mean": 0.5,
        "std": None,
        "min": 0.5,
        "max": 0.5,
    }
    assert across["flips"]["flipped_share"]["mean"] == pytest.approx(0.015)
    assert across["flips"]["flips_per_million_steps"]["mean"] == pytest.approx(150.0)
    assert "## Across runs (run_a, run_b)" in (out / "summary.md").read_text()
    assert (out / "returns.png").stat().st_size > 20_000 and (out / "flips.png").stat().st_size > 20_000


def test_the_flip_share_while_trained_counts_only_the_blocks_that_train_the_task():
    """Blocks vanilla 0-1000, bigleg 1000-2000, vanilla 2000-3000; bigleg upside down mostly
    while it is trained, vanilla mostly while bigleg is."""
    flips = {  # env-steps -> (vanilla's flipped share, bigleg's)
        500: (0.0, 0.0),
        1000: (0.2, 0.0),  # the evaluation at the switch belongs to the block before it
        1500: (0.6, 1.0),
        2000: (0.4, 0.8),
        2500: (0.0, 0.2),
        3000: (0.0, 0.0),
    }
    rows = [
        EvalResult(k, t, k, "?", task, True, 5, 1.0, 0.0, 1.0, 1.0, 1.0, share)
        for k, (t, shares) in enumerate(flips.items())
        for task, share in zip(("vanilla", "bigleg"), shares)
    ]
    rows.append(EvalResult(9, 1500, 9, "?", "bigleg", False, 5, 1.0, 0.0, 1.0, 1.0, 1.0, 0.0))  # stochastic
    run = evaluate_run("r", rows, [("vanilla", 0), ("bigleg", 1000), ("vanilla", 2000)])
    assert run.flipped_share_while_trained == {
        "vanilla": pytest.approx((0.0 + 0.2 + 0.0 + 0.0) / 4),
        "bigleg": pytest.approx((1.0 + 0.8) / 2),
    }
    assert run.flipped_share == {"vanilla": pytest.approx(1.2 / 6), "bigleg": pytest.approx(2.0 / 6)}


def test_an_event_at_the_next_switch_point_still_detects_the_earlier_switch():
    d = score_detection("m", [4000, 4000, 500], [2000, 4000])
    assert d.delays == [2000, None] and d.false_alarm_env_steps == [500, 4000] and d.recall == 0.5


def test_a_folder_that_is_no_bag_is_refused(tmp_path):
    with pytest.raises(NotABag, match="neither a rosbag2 bag"):
        analyse_bags([tmp_path])
    with pytest.raises(ValueError, match="window must be >= 1"):
        analyse_bags([tmp_path], window=0)


def test_evaluation_metrics_forgetting_retention_average_and_forward_transfer(bags, tmp_path):
    """Hand-checked against P_VANILLA / P_BIGLEG (see their table) and a bigleg reference run."""
    reference = tmp_path / "reference"  # a `dpa train --switch-every 0` folder on bigleg
    reference.mkdir()
    rows = [
        EvalResult(k, t, k, "bigleg", "bigleg", True, 8, p, 1.0, p, p, p, 0.0)
        for k, (t, p) in enumerate(((1000, 10.0), (2000, 40.0), (3000, 90.0)))
    ]
    (reference / "eval.jsonl").write_text("".join(json.dumps(dataclasses.asdict(r)) + "\n" for r in rows))
    analysis = analyse_bags([bags[0]], window=WINDOW, references=[reference])
    (run,) = analysis.evaluation
    assert run.evaluations == 10 and run.curves["vanilla"][0] == (1000, 100.0)  # the stochastic rows left out
    assert [(f.task, f.block, f.since, f.before, f.after, f.lowest) for f in run.forgetting] == [
        ("vanilla", 1, 0, 200.0, 120.0, 120.0),
        ("bigleg", 2, 1, 90.0, 60.0, 60.0),
        ("vanilla", 3, 2, 400.0, 380.0, 350.0),
        ("bigleg", 4, 3, 250.0, 230.0, 230.0),
    ]
    assert run.forgetting_per_task == {"vanilla": 50.0, "bigleg": 25.0}  # (80 + 20) / 2, (30 + 20) / 2
    assert run.worst_forgetting_per_task == {"vanilla": 65.0, "bigleg": 25.0}  # (80 + 50) / 2
    assert run.retention_per_task["vanilla"] == pytest.approx((0.6 + 0.95) / 2)
    assert run.retention_per_task["bigleg"] == pytest.approx((60 / 90 + 230 / 250) / 2)
    assert run.worst_retention_per_task["vanilla"] == pytest.approx((0.6 + 350 / 400) / 2)
    assert run.final == {"vanilla": 600.0, "bigleg": 230.0} and run.average_performance == 415.0
    # bigleg's first block is 2000..4000: p/40 at x = 0.5, 1 is 2.0, 2.25 (AUC 2.125); the
    # reference's 0.25, 1.0 (AUC 0.625); FT = (2.125 - 0.625) / (1 - 0.625) = 4
    assert run.forward_transfer == {"vanilla": None, "bigleg": pytest.approx(4.0)}
    assert run.flipped_share == {"vanilla": 0.125, "bigleg": 0.125}

    both = analyse_bags(bags, window=WINDOW)
    across = both.evaluation_across_runs
    final = across.per_task["final"]["vanilla"]  # 600 and 610 (run B adds 10)
    assert (final.runs, final.mean) == (2, 605.0) and 600.0 <= final.ci_low <= final.ci_high <= 610.0
    assert across.per_task["forgetting_per_task"]["bigleg"].mean == 25.0  # differences: the +10 cancels
    assert across.average_performance.mean == 420.0
    assert [t for t, _ in across.curves["bigleg"]] == list(range(1000, 10_001, 1000))
    out = tmp_path / "report"
    files = write_report(both, out)
    assert files.eval_plot == out / "eval.png" and imread(files.eval_plot).shape[1] > 1000
    md = files.summary_md.read_text()
    assert "## Evaluation (every task, all along)" in md and "95 % bootstrap CI" in md


def test_a_reference_that_is_not_evaluations_is_refused(tmp_path):
    reference = tmp_path / "ref"
    reference.mkdir()
    (reference / "eval.jsonl").write_text('{"eval_index": 0, "task": "vanilla"}\n')  # fields missing
    with pytest.raises(NotABag, match="not a file of evaluations"):
        analyse_bags([tmp_path / "nowhere"], references=[reference])
    (reference / "eval.jsonl").write_text("{not json\n")
    with pytest.raises(NotABag, match="not a file of evaluations"):
        analyse_bags([tmp_path / "nowhere"], references=[reference])
