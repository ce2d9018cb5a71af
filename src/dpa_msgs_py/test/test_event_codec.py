import dataclasses

import pytest

from dpa_msgs_py.event_codec import (
    decode_events,
    encode_events,
    episode_event,
    episode_from_event,
    flip_event,
    flip_from_event,
    record_from_values,
    task_change_event,
    task_change_from_event,
)
from dpa_msgs_py.records import FLIP, EpisodeSummary, Event, FlipEvent, MalformedRecord, TaskChange


def summary(**kw) -> EpisodeSummary:
    base = dict(
        env=3,
        task="bigleg",
        episode_return=1234.5678901234,
        unshaped_return=-0.1,
        length=1000,
        flip_steps=12,
        terminated=False,
        env_steps=160000,
    )
    base.update(kw)
    return EpisodeSummary(**base)


def test_episode_summary_round_trips_through_diagnostic_array():
    original = summary()
    msg = encode_events([episode_event(original)], hardware_id="dpa_sim")
    (status,) = msg.status
    assert status.name == "episode" and status.hardware_id == "dpa_sim"
    assert "env 3 on bigleg" in status.message and "flipped 12 steps" in status.message
    (event,) = decode_events(msg)
    assert episode_from_event(event) == original


def test_events_keep_order_and_values():
    events = [
        Event("dynamics", "change vanilla -> bigleg", {"step": "10", "score": "3.5"}),
        Event("reward", "change", {}),
    ]
    assert decode_events(encode_events(events, "dpa_detector")) == events


@pytest.mark.parametrize(
    "key,value,match",
    [
        ("length", "ten", "not a valid int"),
        ("episode_return", "nan", "not a valid float"),
        ("terminated", "yes", "not a valid bool"),
    ],
)
def test_malformed_values_name_the_key(key, value, match):
    event = episode_event(summary())
    event.values[key] = value
    with pytest.raises(MalformedRecord, match=match):
        episode_from_event(event)


def test_missing_values_are_listed():
    with pytest.raises(MalformedRecord, match="missing values"):
        record_from_values(EpisodeSummary, {"env": "1"})


def test_other_status_is_not_an_episode():
    with pytest.raises(MalformedRecord, match="not an episode"):
        episode_from_event(Event("flip", "", {}))


def test_task_change_and_flip_events_round_trip():
    change = TaskChange(
        "dynamics",
        env_steps=1_002_016,
        step_id=62_626,
        from_task="task_0",
        to_task="task_1",
        score=23.25,
        threshold=20.0,
    )
    (event,) = decode_events(encode_events([task_change_event(change)], "dpa_detector"))
    assert event.name == "dynamics" and "task_0 -> task_1" in event.message
    assert task_change_from_event(event) == change
    flip = FlipEvent(FLIP, env=3, env_steps=4_000, step_id=250, pitch=-2.5, steps=10, task="bigleg")
    (event,) = decode_events(encode_events([flip_event(flip)], "dpa_detector"))
    assert event.name == "flip" and flip_from_event(event) == flip


def test_a_task_change_whose_method_disagrees_with_its_name_is_refused():
    change = TaskChange("reward", 1, 1, "task_0", "task_1", 1.0, 0.5)
    event = task_change_event(change)
    event.name = "dynamics"
    with pytest.raises(MalformedRecord, match="carries method"):
        task_change_from_event(event)
    with pytest.raises(MalformedRecord, match="not a flip"):
        flip_from_event(event)


def test_update_stats_round_trip_keeps_none_and_refuses_bad_values():
    from dpa_msgs_py.event_codec import update_stats_event, update_stats_from_event
    from dpa_msgs_py.records import PPOStats, UpdateStats

    losses = dataclasses.replace(PPOStats.skipped(), policy_loss=-0.0625, kl_anchor=0.1 + 0.2, num_anchors=2)
    stats = UpdateStats(
        **vars(losses),
        update=7,
        env_steps=14336,
        task="bigleg",
        episodes=3,
        episode_return_mean=1234.5,
        anchors="vanilla-00001,vanilla-00002",
        warm_started=True,
        anchor_lambda=0.5,
        env_steps_per_s=8000.25,
        wall_s=12.0,
    )
    (event,) = decode_events(encode_events([update_stats_event(stats)], "dpa_learner"))
    assert (
        event.name == "ppo_update"
        and event.values["value_loss"] == ""
        and event.values["warm_started"] == "true"
    )
    assert update_stats_from_event(event) == stats  # floats exactly, None as None
    nan = update_stats_event(dataclasses.replace(stats, value_loss=float("nan")))
    assert update_stats_from_event(nan).value_loss is None  # not finite: not measured
    for key, text, match in (
        ("env_steps", "1.5", "not a valid int"),
        ("update", "", "not a valid int"),
        ("policy_loss", "inf", "not a valid float"),
    ):
        bad = update_stats_event(stats)
        bad.values[key] = text
        with pytest.raises(MalformedRecord, match=match):
            update_stats_from_event(bad)
    with pytest.raises(MalformedRecord, match="not a ppo_update"):
        update_stats_from_event(Event("episode", "", event.values))
