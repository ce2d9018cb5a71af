"""SplitBagWriter without a ROS graph: bags read back by rosbags' AnyReader and by the
independent `mcap` + `mcap-ros2-support` reader; the recorder's config and its YAML file."""

from __future__ import annotations

import math

import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import deserialize_message, serialize_message
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability, QosReliability
from std_msgs.msg import Float64MultiArray, String

from dpa_msgs_py import contract
from dpa_msgs_py.event_codec import decode_events, encode_events
from dpa_msgs_py.records import Event
from dpa_recorder.bag_writer import SplitBagWriter, UnknownMessageType, bag_qos, completed_splits
from dpa_recorder.recorder_config import DEFAULT_TOPICS, RecorderConfig
from dpa_recorder.recorder_node import import_message_type, serves, subscription_qos

T0 = 1_700_000_000 * 10**9  # receive times: ns since the epoch
FLOAT_TYPE, STRING_TYPE, DIAG_TYPE = (
    "std_msgs/msg/Float64MultiArray",
    "std_msgs/msg/String",
    "diagnostic_msgs/msg/DiagnosticArray",
)


def new_writer(path, **kw) -> SplitBagWriter:
    writer = SplitBagWriter(path, **kw)
    writer.add_topic("/dpa/task", STRING_TYPE, [bag_qos(contract.TASK.qos)])
    writer.add_topic("/dpa/step", FLOAT_TYPE, [bag_qos(contract.STEP.qos)])
    writer.add_topic("/diagnostics", DIAG_TYPE, [bag_qos(contract.DIAGNOSTICS.qos)])
    return writer


def row(i: int) -> bytes:
    return serialize_message(Float64MultiArray(data=[float(i)] * 100))  # ~830 bytes of CDR


def task(name: str) -> bytes:
    return serialize_message(String(data=name))


def read_any(split):
    """[(topic, receive ns, decoded message)] of one split, via rosbags' AnyReader."""
    with AnyReader([split]) as reader:
        return [(c.topic, ts, reader.deserialize(raw, c.msgtype)) for c, ts, raw in reader.messages()]


def read_mcap(split):
    """[(topic, log time, decoded message)] and the channels, via the `mcap` reader."""
    (path,) = split.glob("*.mcap")
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        messages = [
            (ch.topic, m.log_time, msg) for _, ch, m, msg in reader.iter_decoded_messages(log_time_order=True)
        ]
        channels = {ch.topic: ch for ch in reader.get_summary().channels.values()}
    return messages, channels


def test_split_by_bytes_gives_complete_bags_that_both_readers_decode(tmp_path):
    out = tmp_path / "run"
    closed = []
    with new_writer(out, split_bytes=20_000, on_split_closed=closed.append) as writer:
        writer.write("/dpa/task", task("vanilla"), T0)
        for i in range(100):
            if i == 50:
                writer.write("/dpa/task", task("bigleg"), T0 + i * 1000 + 1)
            writer.write("/dpa/step", row(i), T0 + (i + 1) * 1000)
    splits = completed_splits(out)
    assert [s.path for s in writer.splits] == [s.path for s in closed] == splits
    assert len(splits) >= 4 and [p.name for p in splits][:2] == ["split_0000", "split_0001"]
    assert all(s.bytes < 20_000 + 1000 for s in writer.splits)  # closed at the first message past the limit

    steps, tasks_at_start, seen = [], [], set()
    for split in splits:
        by_any = read_any(split)
        by_mcap, channels = read_mcap(split)
        assert [(t, ts) for t, ts, _ in by_any] == [(t, ts) for t, ts, _ in by_mcap]
        for (topic, _, a), (_, _, m) in zip(by_any, by_mcap):
            if topic == "/dpa/step":
                assert list(a.data) == list(m.data) and len(m.data) == 100
            else:
                assert a.data == m.data
        first_topic, _, first = by_any[0]
        assert first_topic == "/dpa/task"  # every split starts knowing the task (repeat_latched)
        tasks_at_start.append(first.data)
        # /dpa/step is latched too: each split repeats the last one, with its receive time.
        steps += [int(m.data[0]) for t, ts, m in by_mcap if t == "/dpa/step" and (t, ts) not in seen]
        seen |= {(t, ts) for t, ts, _ in by_mcap}
        qos = yaml.safe_load(channels["/dpa/task"].metadata["offered_qos_profiles"])
        assert qos[0]["durability"] == "transient_local" and qos[0]["reliability"] == "reliable"
    assert steps == list(range(100))  # nothing lost or doubled at the split boundaries
    assert tasks_at_start[0] == "vanilla" and tasks_at_start[-1] == "bigleg"


def test_offered_qos_is_in_the_metadata_as_rosbag2_writes_it(tmp_path):
    best_effort = QoSProfile(
        depth=5, reliability=ReliabilityPolicy.BEST_EFFORT, durability=DurabilityPolicy.VOLATILE
    )
    with SplitBagWriter(tmp_path / "run") as writer:
        writer.add_topic("/dpa/task", STRING_TYPE, [bag_qos(contract.TASK.qos)])
        writer.add_topic("/scan", FLOAT_TYPE, [bag_qos(best_effort), bag_qos(contract.ACTION.qos)])
        writer.write("/dpa/task", task("vanilla"), T0)
    (split,) = completed_splits(tmp_path / "run")
    info = yaml.safe_load((split / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["version"] == 9 and info["storage_identifier"] == "mcap" and info["message_count"] == 1
    topics = {t["topic_metadata"]["name"]: t for t in info["topics_with_message_count"]}
    assert topics["/scan"]["message_count"] == 0  # every recorded topic is listed, as rosbag2 does
    task_qos = topics["/dpa/task"]["topic_metadata"]["offered_qos_profiles"]
    assert task_qos == [
        {
            "history": "keep_last",
            "depth": 1,
            "reliability": "reliable",
            "durability": "transient_local",
            "deadline": {"sec": 0, "nsec": 0},
            "lifespan": {"sec": 0, "nsec": 0},
            "liveliness": "system_default",
            "liveliness_lease_duration": {"sec": 0, "nsec": 0},
            "avoid_ros_namespace_conventions": False,
        }
    ]
    scan_qos = topics["/scan"]["topic_metadata"]["offered_qos_profiles"]
    assert [q["reliability"] for q in scan_qos] == ["best_effort", "reliable"] and scan_qos[0]["depth"] == 5
    with AnyReader([split]) as reader:
        conn = {c.topic: c for c in reader.connections}
        assert conn["/dpa/task"].ext.offered_qos_profiles[0].durability == QosDurability.TRANSIENT_LOCAL
        assert conn["/scan"].ext.offered_qos_profiles[0].reliability == QosReliability.BEST_EFFORT


def test_split_by_receive_time_and_an_idle_split_is_closed_by_tick(tmp_path):
    out = tmp_path / "run"
    writer = new_writer(out, split_seconds=1.0)
    for k in range(14):  # 0 .. 3.25 s, every 0.25 s
        writer.write("/dpa/step", row(k), T0 + k * 250_000_000)
    assert len(writer.splits) == 3 and writer.current_path is not None
    writer.tick(T0 + 3_900_000_000)
    assert writer.current_path is not None  # not due yet: the split started at 3.0 s
    writer.tick(T0 + 4_000_000_000)
    assert writer.current_path is None and len(completed_splits(out)) == 4
    counts = [len(read_any(s)) for s in completed_splits(out)]
    assert counts == [4, 1 + 4, 1 + 4, 1 + 2]  # later splits start with the latched /dpa/step again
    writer.write("/dpa/step", row(99), T0 + 10 * 10**9)  # the next message opens the next split
    assert writer.current_path.name == "split_0004"
    writer.close()
    writer.close()
    assert len(completed_splits(out)) == 5


def test_without_limits_everything_goes_to_one_split(tmp_path):
    with new_writer(tmp_path / "run") as writer:
        for k in range(300):
            writer.write("/dpa/step", row(k), T0 + k * 10**9)
    (split,) = completed_splits(tmp_path / "run")
    assert len(read_any(split)) == 300


def test_sqlite3_storage(tmp_path):
    events = [Event(name="dpa_sim", message="ok", values={"task": "vanilla", "env_steps": "12"})]
    with new_writer(tmp_path / "run", storage="sqlite3", split_bytes=300) as writer:
        writer.write("/dpa/task", task("vanilla"), T0)
        for k in range(6):
            writer.write("/diagnostics", serialize_message(encode_events(events, "dpa_sim")), T0 + k + 1)
    splits = completed_splits(tmp_path / "run")
    assert len(splits) >= 2 and all(list(s.glob("*.db3")) and not list(s.glob("*.mcap")) for s in splits)
    info = yaml.safe_load((splits[0] / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert info["storage_identifier"] == "sqlite3"
    with AnyReader(splits) as reader:  # a whole run at once, in time order
        diags = [
            reader.deserialize(raw, c.msgtype) for c, _, raw in reader.messages() if c.topic == "/diagnostics"
        ]
        raw_diag = next(raw for c, _, raw in reader.messages() if c.topic == "/diagnostics")
    assert len(diags) == 6 and diags[0].status[0].values[0].key == "task"
    # The bytes in the bag are the CDR rclpy sent: the project's own codec reads them back.
    assert decode_events(deserialize_message(raw_diag, DiagnosticArray))[0].values["env_steps"] == "12"


def test_an_unfinished_split_is_not_a_completed_one(tmp_path):
    out = tmp_path / "run"
    writer = new_writer(out, split_bytes=3000, repeat_latched=False)
    for k in range(10):  # 4 rows (~830 bytes each) fill a split
        writer.write("/dpa/step", row(k), T0 + k)
    # As after a SIGKILL: the open split has its storage file but no metadata.yaml.
    assert writer.current_path is not None and not (writer.current_path / "metadata.yaml").exists()
    assert completed_splits(out) == [s.path for s in writer.splits] and len(writer.splits) == 2
    assert [int(m.data[0]) for s in completed_splits(out) for _, _, m in read_any(s)] == list(range(8))


def test_a_recorder_started_again_appends_splits_after_the_earlier_ones(tmp_path):
    out = tmp_path / "run"
    first = new_writer(out, split_bytes=3000, repeat_latched=False)
    for k in range(10):  # two complete splits and an unfinished third (killed)
        first.write("/dpa/step", row(k), T0 + k)
    again = new_writer(out, split_bytes=3000, repeat_latched=False, append=True)
    for k in range(10, 14):
        again.write("/dpa/step", row(k), T0 + k)
    again.close()
    assert [p.name for p in completed_splits(out)] == ["split_0000", "split_0001", "split_0003"]
    assert [int(m.data[0]) for s in completed_splits(out) for _, _, m in read_any(s)] == [
        *range(8),
        *range(10, 14),
    ]


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"storage": "zip"}, "storage must be one of"),
        ({"split_bytes": -1}, "split_bytes and split_seconds must be >= 0"),
        ({"split_seconds": math.nan}, "split_seconds must be >= 0"),
        ({"split_seconds": math.inf}, "split_seconds must be >= 0"),
    ],
)
def test_bad_writer_arguments_are_refused(tmp_path, kw, match):
    with pytest.raises(ValueError, match=match):
        SplitBagWriter(tmp_path / "run", **kw)


def test_writer_refuses_a_used_folder_unknown_types_and_unknown_topics(tmp_path):
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "split_0000").mkdir()
    with pytest.raises(ValueError, match="exists and is not an empty folder"):
        SplitBagWriter(tmp_path / "used")
    writer = SplitBagWriter(tmp_path / "run")
    with pytest.raises(UnknownMessageType, match="nope_msgs/msg/Nope"):
        writer.add_topic("/x", "nope_msgs/msg/Nope")
    with pytest.raises(UnknownMessageType, match="is not Jazzy's"):
        writer.add_topic(
            "/dpa/task", STRING_TYPE, type_hash="RIHS01_" + "ab" * 32
        )  # another String definition
    writer.add_topic("/dpa/task", STRING_TYPE, type_hash="RIHS01_" + "0" * 64)  # rmw's "no hash": accepted
    writer.add_topic("/s", STRING_TYPE, type_hash=writer.typestore.hash_rihs01(STRING_TYPE))
    with pytest.raises(ValueError, match="already recorded"):
        writer.add_topic("/dpa/task", STRING_TYPE)
    with pytest.raises(ValueError, match="was not added"):
        writer.write("/y", task("a"), T0)
    writer.close()
    assert completed_splits(tmp_path / "run") == []  # no message, no split


# --- the node's helpers (need rclpy's types, not a graph) -----------------------------------


def test_message_types_are_imported_by_name():
    assert import_message_type(STRING_TYPE) is String
    assert import_message_type(DIAG_TYPE) is DiagnosticArray
    for bad in ("nope_msgs/msg/Nope", "std_msgs/msg/Nope", "std_srvs/srv/Trigger", "String"):
        with pytest.raises(ImportError):
            import_message_type(bad)


def test_subscription_qos_asks_only_what_every_publisher_offers():
    latched = subscription_qos([contract.TASK.qos])
    assert (
        latched.durability == DurabilityPolicy.TRANSIENT_LOCAL
        and latched.reliability == ReliabilityPolicy.RELIABLE
    )
    mixed = subscription_qos(
        [
            contract.TASK.qos,
            contract.ACTION.qos,
            QoSProfile(depth=500, reliability=ReliabilityPolicy.BEST_EFFORT),
        ]
    )
    assert (
        mixed.durability == DurabilityPolicy.VOLATILE and mixed.reliability == ReliabilityPolicy.BEST_EFFORT
    )
    assert mixed.depth == 500


def test_an_offer_serves_a_request_no_stronger_than_itself():
    latched, volatile, best_effort = (
        contract.TASK.qos,
        contract.EPISODE.qos,
        QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT),
    )
    assert serves(latched, latched) and serves(latched, volatile) and serves(volatile, volatile)
    assert not serves(volatile, latched)  # a volatile `ros2 topic pub` of /dpa/task
    assert not serves(best_effort, volatile) and serves(volatile, best_effort)


# --- configuration --------------------------------------------------------------------------


def test_default_topics_are_the_low_rate_dpa_topics():
    cfg = RecorderConfig()
    cfg.validate()
    assert cfg.topics == DEFAULT_TOPICS and "/dpa/task" in cfg.topics and "/diagnostics" in cfg.topics
    assert contract.STEP.name not in cfg.topics and contract.ACTION.name not in cfg.topics
    assert cfg.run_dir().startswith("dpa_bag_") and RecorderConfig(out_dir="bags/a").run_dir() == "bags/a"


@pytest.mark.parametrize(
    "kw,match",
    [
        ({"topics": []}, "at least one topic"),
        ({"topics": ["dpa/task"]}, "not an absolute ROS topic name"),
        ({"topics": ["/dpa//task"]}, "not an absolute ROS topic name"),
        ({"topics": ["/dpa/task", "/dpa/task"]}, "twice"),
        ({"storage": "bag"}, "storage must be one of"),
        ({"split_bytes": -5}, "split_bytes must be >= 0"),
        ({"split_seconds": -1.0}, "split_seconds must be"),
        ({"split_seconds": math.inf}, "split_seconds must be"),
        ({"discovery_period_s": 0.0}, "discovery_period_s must be"),
    ],
)
def test_bad_config_is_refused(kw, match):
    with pytest.raises(ValueError, match=match):
        RecorderConfig(**kw).validate()
