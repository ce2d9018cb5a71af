"""recorder_node for real: a free-running sim_node and the recorder as processes on the test's
domain; the bags are read back with rosbags' AnyReader and with the independent `mcap` reader."""

from __future__ import annotations

import io
import signal
import time

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from PIL import Image
from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message
from rclpy.time import Time
from rosbags.highlevel import AnyReader
from sensor_msgs.msg import CompressedImage
from std_msgs.msg import Float64MultiArray, String

from dpa_bringup.graph_client import GraphClient
from dpa_msgs_py import contract
from dpa_msgs_py.batch_codec import decode_step
from dpa_msgs_py.event_codec import (
    decode_events,
    encode_events,
    episode_from_event,
    update_stats_event,
    update_stats_from_event,
)
from dpa_msgs_py.records import PPOStats, UpdateStats
from dpa_recorder.bag_writer import completed_splits
from dpa_recorder.recorder_config import DEFAULT_TOPICS

SIM = "dpa_sim.sim_node"
RECORDER = "dpa_recorder.recorder_node"
WAIT = 20.0
EPISODE_STEPS = 20  # 0.4 s at 50 Hz: several finished episodes in a short recording
SIM_PARAMS = {
    "autostep_hz": 50.0,
    "num_envs": 2,
    "idle_action": "random",
    "max_episode_steps": EPISODE_STEPS,
    "diagnostics_period_s": 0.2,
}
PYTHON_TYPES = {
    "std_msgs/msg/String": String,
    "std_msgs/msg/Float64MultiArray": Float64MultiArray,
    "diagnostic_msgs/msg/DiagnosticArray": DiagnosticArray,
}


def read_split(split):
    """Every message of one split as (topic, receive ns, raw CDR), checked three ways: rosbags
    deserializes it, the mcap reader decodes the same messages, and the counts match metadata.yaml."""
    with AnyReader([split]) as reader:
        messages = [(c.topic, ts, raw) for c, ts, raw in reader.messages()]
        for c, _, raw in reader.messages():
            reader.deserialize(raw, c.msgtype)
    (path,) = split.glob("*.mcap")
    with open(path, "rb") as f:
        decoded = [
            (ch.topic, m.log_time)
            for _, ch, m, _ in make_reader(f, decoder_factories=[DecoderFactory()]).iter_decoded_messages(
                log_time_order=True
            )
        ]
    assert sorted(decoded) == sorted((t, ts) for t, ts, _ in messages)
    info = yaml.safe_load((split / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["message_count"] == len(messages)
    for entry in info["topics_with_message_count"]:
        assert entry["message_count"] == sum(t == entry["topic_metadata"]["name"] for t, _, _ in messages)
    return messages, {
        e["topic_metadata"]["name"]: e["topic_metadata"] for e in info["topics_with_message_count"]
    }


def as_ros(topic_meta: dict, raw: bytes):
    """The bytes in the bag are what the sim published: rclpy reads them back as its message."""
    return deserialize_message(raw, PYTHON_TYPES[topic_meta["type"]])


def logged(proc, *lines: str) -> bool:
    text = proc.log_path.read_text(errors="replace")
    return all(line in text for line in lines)


def test_records_the_latched_task_and_the_sims_episodes_and_diagnostics(start_node, client, tmp_path):
    start_node(SIM, SIM_PARAMS)
    tasks = client.collect(contract.TASK)
    client.wait_for(lambda: tasks, WAIT, "the sim's /dpa/task")  # published before the recorder exists
    out = tmp_path / "bag"
    episodes, statuses = client.collect(contract.EPISODE), client.collect(contract.DIAGNOSTICS)
    started_ns = time.time_ns()
    rec = start_node(RECORDER, {"out_dir": str(out), "discovery_period_s": 0.2})
    # The recorder subscribes at its start; what it waits for here is the first message of
    # each (a match over DDS, which a loaded machine makes slowly).
    client.wait_for(
        lambda: logged(
            rec,
            *(f"{t.name}: first message" for t in (contract.TASK, contract.EPISODE, contract.DIAGNOSTICS)),
        ),
        WAIT,
        f"the recorder's first messages; its log:\n{rec.log_tail()}",
    )
    # Recording until what the checks below count (2 episodes, 5 statuses) has been sent since,
    # and one more of each: the last may still wait in the recorder's queue at the stop.
    seen = len(episodes), len(statuses)
    client.wait_for(
        lambda: len(episodes) >= seen[0] + 3 and len(statuses) >= seen[1] + 6, WAIT, "episodes and statuses"
    )
    assert rec.stop() == 0, rec.log_tail()  # SIGINT: a clean close
    stopped_ns = time.time_ns()
    assert logged(rec, f"closed {out}: 1 split(s)")

    (split,) = completed_splits(out)  # the default limits do not split a short run
    messages, meta = read_split(split)
    # The configured topics that have a publisher (the detector and the learner are not running).
    assert set(meta) == {contract.TASK.name, contract.EPISODE.name, contract.DIAGNOSTICS.name}
    assert all(started_ns < ts < stopped_ns for _, ts, _ in messages)
    assert [ts for _, ts, _ in messages] == sorted(ts for _, ts, _ in messages)
    by_topic = {topic: [as_ros(meta[topic], raw) for t, _, raw in messages if t == topic] for topic in meta}

    assert [m.data for m in by_topic[contract.TASK.name]] == ["vanilla"]  # latched: sent once, before we came
    assert meta[contract.TASK.name]["offered_qos_profiles"][0]["durability"] == "transient_local"
    assert meta[contract.EPISODE.name]["offered_qos_profiles"][0]["durability"] == "volatile"
    episodes = [episode_from_event(e) for m in by_topic[contract.EPISODE.name] for e in decode_events(m)]
    assert len(episodes) >= 2 and all(e.length == EPISODE_STEPS and e.task == "vanilla" for e in episodes)
    health = [e.values for m in by_topic[contract.DIAGNOSTICS.name] for e in decode_events(m)]
    assert len(health) >= 5 and all(v["task"] == "vanilla" for v in health)
    assert [int(v["env_steps"]) for v in health] == sorted(int(v["env_steps"]) for v in health)


def test_a_publisher_that_comes_later_loses_no_message_to_the_bag(start_node, client, tmp_path):
    # No discovery tick in this test: what subscribes is the recorder's start, before any
    # publisher, and DDS matches the publisher to it (a learner's first updates, at once).
    out = tmp_path / "bag"
    rec = start_node(RECORDER, {"out_dir": str(out), "discovery_period_s": 3600.0})
    client.wait_for(
        lambda: all(client.node.count_subscribers(t) for t in DEFAULT_TOPICS),
        WAIT,
        f"the recorder's subscriptions, with no publisher yet; its log:\n{rec.log_tail()}",
    )
    stats = client.publisher(contract.LEARNER_STATS)
    client.wait_for(lambda: stats.get_subscription_count() >= 1, WAIT, "the match with the recorder")
    sent = [update_stats_event(UpdateStats(**vars(PPOStats.skipped()), update=k)) for k in range(1, 6)]
    for event in sent:  # at once: a subscription made at a discovery tick would miss these
        stats.publish(encode_events([event], "test"))
    client.wait_for(lambda: logged(rec, "/dpa/learner/stats: first message"), WAIT, "the first message")
    time.sleep(1.0)  # the other four came in the same burst
    assert rec.stop() == 0, rec.log_tail()

    (split,) = completed_splits(out)
    messages, meta = read_split(split)
    assert set(meta) == {contract.LEARNER_STATS.name}  # a topic enters the bag with its first message
    got = [update_stats_from_event(decode_events(as_ros(meta[t], raw))[0]).update for t, _, raw in messages]
    assert got == [1, 2, 3, 4, 5]
    assert meta[contract.LEARNER_STATS.name]["offered_qos_profiles"][0]["reliability"] == "reliable"


def test_a_publisher_that_cannot_serve_the_contract_qos_is_recorded_too(start_node, client, tmp_path):
    # /dpa/task is latched in the contract; a volatile publisher (`ros2 topic pub`'s kind)
    # does not match that subscription, so the recorder subscribes again with what it offers.
    out = tmp_path / "bag"
    rec = start_node(RECORDER, {"out_dir": str(out), "discovery_period_s": 0.2})
    volatile = QoSProfile(
        depth=1, reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE
    )
    task = client.node.create_publisher(String, contract.TASK.name, volatile)
    client.wait_for(lambda: task.get_subscription_count() >= 1, WAIT, f"a match; log:\n{rec.log_tail()}")
    # the recorder logs its new subscription just after making it: the match can come first
    again = "recording /dpa/task (std_msgs/msg/String, reliable, volatile) again"
    client.wait_for(lambda: logged(rec, again), WAIT, f"the new subscription's line; log:\n{rec.log_tail()}")
    task.publish(String(data="bigleg"))
    client.wait_for(
        lambda: logged(rec, "/dpa/task: first message"), WAIT, f"the message; log:\n{rec.log_tail()}"
    )
    assert rec.stop() == 0, rec.log_tail()
    (split,) = completed_splits(out)
    messages, meta = read_split(split)
    assert [as_ros(meta[t], raw).data for t, _, raw in messages] == ["bigleg"]
    assert meta[contract.TASK.name]["offered_qos_profiles"][0]["durability"] == "volatile"


def test_a_publisher_of_another_type_cannot_change_a_topics_type_in_the_bag(
    start_node, client, domain_id, tmp_path
):
    # One bag connection has one type. A second publisher on /dpa/task with another type, whose
    # name sorts first (graph queries list a topic's types sorted), must not make the recorder
    # subscribe with that type and write its bytes under std_msgs/String.
    out = tmp_path / "bag"
    rec = start_node(RECORDER, {"out_dir": str(out), "discovery_period_s": 0.2})
    task = client.publisher(contract.TASK)
    client.wait_for(lambda: task.get_subscription_count() >= 1, WAIT, f"a match; log:\n{rec.log_tail()}")
    task.publish(String(data="vanilla"))
    client.wait_for(
        lambda: logged(rec, "/dpa/task: first message"), WAIT, f"the message; log:\n{rec.log_tail()}"
    )
    reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
    # Fast DDS keeps one type per topic name in a participant: the other type needs its own.
    with GraphClient("dpa_test_other_type", domain_id=domain_id) as other:
        wrong = other.node.create_publisher(Float64MultiArray, contract.TASK.name, reliable)
        client.wait_for(
            lambda: logged(rec, "std_msgs/msg/Float64MultiArray"),
            WAIT,
            f"the recorder's discovery of the other type; log:\n{rec.log_tail()}",
        )
        for k in range(3):
            wrong.publish(Float64MultiArray(data=[float(k)]))
        assert wrong.wait_for_all_acked(Duration(seconds=WAIT))
        task.publish(String(data="bigleg"))
        assert task.wait_for_all_acked(Duration(seconds=WAIT))
        time.sleep(0.5)  # acknowledged by DDS; the recorder's callback runs right after
    assert rec.stop() == 0, rec.log_tail()
    (split,) = completed_splits(out)
    messages, meta = read_split(split)
    assert meta[contract.TASK.name]["type"] == "std_msgs/msg/String"
    assert [as_ros(meta[t], raw).data for t, _, raw in messages] == ["vanilla", "bigleg"]
    assert logged(
        rec, "/dpa/task also has type(s) ['std_msgs/msg/Float64MultiArray']; keeping std_msgs/msg/String"
    )


def test_sigterm_closes_the_bag_like_ctrl_c(start_node, client, tmp_path):
    start_node(SIM, SIM_PARAMS)
    out = tmp_path / "bag"
    rec = start_node(RECORDER, {"out_dir": str(out), "split_seconds": 1.0, "discovery_period_s": 0.2})
    client.wait_for(
        lambda: len(completed_splits(out)) >= 1, WAIT, f"a completed split; log:\n{rec.log_tail()}"
    )
    rec.proc.send_signal(signal.SIGTERM)
    assert rec.proc.wait(15) == 0, rec.log_tail()
    # the split being written when the signal came is complete too
    assert completed_splits(out) == sorted(out.glob("split_*")) and "closed" in rec.log_tail(5)


def test_sigkill_loses_only_the_split_being_written(start_node, client, tmp_path):
    start_node(SIM, SIM_PARAMS)
    out = tmp_path / "bag"
    rec = start_node(
        RECORDER,
        {
            "out_dir": str(out),
            "split_seconds": 1.0,
            "discovery_period_s": 0.2,
            "topics": DEFAULT_TOPICS + [contract.STEP.name],
        },
    )
    client.wait_for(
        lambda: len(completed_splits(out)) >= 3, WAIT, f"three completed splits; log:\n{rec.log_tail()}"
    )
    rec.proc.kill()
    assert rec.proc.wait(10) == -9

    done = completed_splits(out)
    folders = sorted(out.glob("split_*"))
    assert len(done) >= 3 and folders[: len(done)] == done and len(folders) - len(done) <= 1
    if len(folders) > len(done):  # killed while writing: that split has no metadata, so readers skip it
        # (its .mcap may not exist yet: rosbags makes the folder first, then the file)
        assert not (folders[-1] / "metadata.yaml").exists()
        assert {p.suffix for p in folders[-1].iterdir()} <= {".mcap"}

    step_ids, seen, boundaries = [], set(), []
    for split in done:
        messages, meta = read_split(split)
        # A new split starts with the latched state. (The first split starts with whatever
        # came first: the recorder may subscribe to /dpa/task a discovery round after others.)
        if split != done[0]:
            assert messages[0][0] in (contract.TASK.name, contract.STEP.name)
        assert "vanilla" in [as_ros(meta[t], raw).data for t, _, raw in messages if t == contract.TASK.name]
        new = [
            (t, ts, raw) for t, ts, raw in messages if (t, ts) not in seen
        ]  # drop repeats of latched messages
        seen |= {(t, ts) for t, ts, _ in messages}
        boundaries.append(len(step_ids))
        step_ids += [
            decode_step(as_ros(meta[t], raw)).step_id for t, _, raw in new if t == contract.STEP.name
        ]
    # Every step batch the sim published while we recorded is in the completed splits, once,
    # in order: nothing lost or doubled where one split ends and the next begins.
    assert len(step_ids) >= 100 and step_ids == list(range(step_ids[0], step_ids[0] + len(step_ids))), (
        boundaries
    )


@pytest.mark.parametrize(
    "args,match",
    [
        (["-p", "storage:=zip"], "storage must be one of"),
        (["-p", "topics:=[dpa/task]"], "not an absolute ROS topic name"),
    ],
)
def test_bad_configuration_exits_with_a_clear_reason(refuses_configuration, tmp_path, args, match):
    refuses_configuration(RECORDER, ["-p", f"out_dir:={tmp_path / 'bag'}", *args], match)


def test_the_sims_camera_is_recorded_as_jpeg_frames_of_the_configured_size(start_node, client, tmp_path):
    camera = {"camera_hz": 10.0, "camera_width": 160, "camera_height": 96}
    out = tmp_path / "bag"
    rec = start_node(
        RECORDER, {"out_dir": str(out), "discovery_period_s": 0.2, "topics": [contract.CAMERA.name]}
    )
    start_node(SIM, SIM_PARAMS | camera)
    frames = client.collect(contract.CAMERA)
    client.wait_for(
        lambda: logged(rec, f"{contract.CAMERA.name}: first message"), WAIT, f"the recorder: {rec.log_tail()}"
    )
    # Recording on until five more frames went out: best effort, some may not reach the bag.
    seen = len(frames)
    client.wait_for(lambda: len(frames) >= seen + 5, WAIT, "five more camera frames")
    assert rec.stop() == 0, rec.log_tail()
    (split,) = completed_splits(out)
    messages, meta = read_split(split)
    assert meta[contract.CAMERA.name]["offered_qos_profiles"][0]["reliability"] == "best_effort"
    images = [deserialize_message(raw, CompressedImage) for _, _, raw in messages]
    assert len(images) >= 2 and all(
        m.format == "jpeg" and m.header.frame_id == "dpa_sim/env_0" for m in images
    )
    stamps = [Time.from_msg(m.header.stamp).nanoseconds for m in images]
    assert stamps == sorted(stamps) and len(set(stamps)) == len(stamps)
    pictures = [np.asarray(Image.open(io.BytesIO(bytes(m.data)))) for m in images]
    assert all(p.shape == (96, 160, 3) and p.std() > 10 for p in pictures)  # the size asked for, not blank
    assert any(not np.array_equal(pictures[0], p) for p in pictures[1:])  # the cheetah moves
