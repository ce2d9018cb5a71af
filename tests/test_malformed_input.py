"""What the nodes do with a malformed message, without ROS graphs: every message that
dpa_bringup.malformed_messages makes is refused by the decoding and checks its reader runs
(so the fuzz test of the nodes can count them exactly), and the decoders, given anything at
all, raise MalformedRecord (ValueError for a policy) and nothing else. Hypothesis draws the
breakages; a failure shrinks to the simplest message that gets through or crashes."""

from __future__ import annotations

import array
import functools

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, UInt8MultiArray

from dpa_bringup.malformed_messages import (
    example_eval,
    example_policy,
    example_task_change,
    junk_events,
    malformed,
    wrong_shape_table,
)
from dpa_detector.config import DetectorConfig
from dpa_detector.detection_session import DetectionSession
from dpa_evaluator.config import EvaluatorConfig
from dpa_evaluator.evaluation import evaluate_policy
from dpa_msgs_py import contract
from dpa_msgs_py.batch_codec import decode_action, decode_step, encode_action, encode_step
from dpa_msgs_py.event_codec import (
    decode_events,
    eval_result_from_event,
    flip_from_event,
    task_change_from_event,
    update_stats_from_event,
)
from dpa_msgs_py.policy_codec import decode_policy
from dpa_msgs_py.records import ActionBatch, MalformedRecord
from dpa_sim.config import SimConfig
from dpa_sim.sim_session import SimSession

ENVS, ACT_DIM = 3, 6
FUZZ = settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@functools.cache
def good_step():
    return encode_step(SimSession(SimConfig(num_envs=ENVS)).current.batch)


def good_action():
    return encode_action(ActionBatch(7, np.zeros((ENVS, ACT_DIM))))


good_policy = functools.cache(example_policy)


QUICK_EVALUATION = EvaluatorConfig(eval_episodes=1, max_episode_steps=3, tasks=["vanilla"])


def refused_policy(msg) -> bool:
    """What evaluator_node does with a policy: decode, then evaluate; refused = ValueError."""
    try:
        evaluate_policy(decode_policy(msg), QUICK_EVALUATION)
    except ValueError:  # MalformedRecord too
        return True
    return False


def refused_events(msg, decode) -> bool:
    """A learner counts an event message as malformed when it has no status or one that does not decode."""
    if not msg.status:
        return True
    for event in decode_events(msg):
        try:
            decode(event)
        except MalformedRecord:
            return True
    return False


def raises_malformed(decode, msg) -> bool:
    try:
        decode(msg)
    except MalformedRecord:
        return True
    return False


def test_every_topic_a_node_reads_has_a_way_to_break_it():
    for topic in {t for topics in contract.READERS.values() for t in topics}:
        good = {"/dpa/step": good_step, "/dpa/action": good_action, "/dpa/eval": example_eval}
        good |= {"/dpa/task_change": example_task_change, "/dpa/policy": good_policy}
        kind, _ = malformed(topic, good[topic.name](), __import__("random").Random(0))
        assert kind


@FUZZ
@given(st.randoms(use_true_random=False))
def test_every_broken_action_is_refused_by_the_sim(rng):
    kind, msg = malformed(contract.ACTION, good_action(), rng)
    assert raises_malformed(lambda m: decode_action(m, ENVS, ACT_DIM), msg), kind
    kind, msg = wrong_shape_table(good_action(), rng)
    assert raises_malformed(lambda m: decode_action(m, ENVS, ACT_DIM), msg), kind


@FUZZ
@given(st.randoms(use_true_random=False))
def test_every_broken_step_batch_is_refused_by_the_learner_and_the_detector(rng):
    kind, msg = malformed(contract.STEP, good_step(), rng)
    assert raises_malformed(decode_step, msg), kind
    # a whole layout of another shape: refused once the stream's shape is known
    session = DetectionSession(DetectorConfig(methods=["reward"]))
    reference = decode_step(good_step())
    session.observe(reference)
    kind, msg = wrong_shape_table(good_step(), rng)
    batch = decode_step(msg)
    assert batch.shape != reference.shape, kind
    with pytest.raises(MalformedRecord, match="the stream's is"):
        session.observe(batch)


@FUZZ
@given(st.randoms(use_true_random=False))
def test_every_broken_event_is_refused_by_the_learner(rng):
    kind, msg = malformed(contract.EVAL, example_eval(), rng)
    assert refused_events(msg, eval_result_from_event), kind
    kind, msg = malformed(contract.TASK_CHANGE, example_task_change(), rng)
    assert refused_events(msg, task_change_from_event), kind


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.randoms(use_true_random=False))
def test_every_broken_policy_is_refused_by_the_evaluator(rng):
    assert not refused_policy(good_policy())
    kind, msg = malformed(contract.POLICY, good_policy(), rng)
    assert refused_policy(msg), kind


# --- anything at all -----------------------------------------------------------------------------

LABELS = st.one_of(
    st.sampled_from(["env", "step", "step,action.0", "task=vanilla", "task=", "obs.x", ""]),
    st.text(max_size=30),
)
CELLS = st.floats(allow_nan=True, allow_infinity=True, width=64)


@st.composite
def tables(draw) -> Float64MultiArray:
    """Any Float64MultiArray: labels, sizes and offsets of any kind, any values (NaN, Inf)."""
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(
            label=draw(LABELS), size=draw(st.integers(0, 40)), stride=draw(st.integers(0, 99))
        )
        for _ in range(draw(st.integers(0, 4)))
    ]
    msg.layout.data_offset = draw(st.integers(0, 5))
    msg.data = array.array("d", draw(st.lists(CELLS, max_size=120)))
    return msg


@FUZZ
@given(tables())
def test_the_table_decoders_take_anything_and_raise_only_malformed(msg):
    for decode in (decode_step, lambda m: decode_action(m, ENVS, ACT_DIM)):
        try:
            decode(msg)
        except MalformedRecord:
            pass


@FUZZ
@given(st.randoms(use_true_random=False))
def test_the_event_decoders_take_anything_and_raise_only_malformed(rng):
    msg = junk_events(rng)
    for event in decode_events(msg):
        for decode in (
            eval_result_from_event,
            task_change_from_event,
            flip_from_event,
            update_stats_from_event,
        ):
            try:
                decode(event)
            except MalformedRecord:
                pass


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=400))
def test_the_policy_decoder_takes_any_bytes_and_raises_only_malformed(data):
    msg = UInt8MultiArray()
    msg.data = data
    assert refused_policy(msg)
