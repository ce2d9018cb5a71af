import numpy as np
import pytest
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from dpa_msgs_py.batch_codec import (
    MalformedMessage,
    decode_action,
    decode_step,
    decode_table,
    encode_action,
    encode_step,
    encode_table,
)
from dpa_msgs_py.records import REWARD_PARTS, ActionBatch, MalformedRecord, StepBatch

OBS_NAMES = ("a", "b", "c")


def make_step(n=4, seed=0, task="bigleg", is_reset=False) -> StepBatch:
    rng = np.random.default_rng(seed)
    return StepBatch(
        step_id=41,
        obs=rng.normal(size=(n, 3)),
        final_obs=rng.normal(size=(n, 3)),
        action=rng.uniform(-1, 1, size=(n, 2)),
        env_steps=4096,
        action_names=("x", "y"),
        reward=rng.normal(size=n),
        reward_parts=rng.normal(size=(n, len(REWARD_PARTS))),
        terminated=rng.random(n) < 0.5,
        truncated=rng.random(n) < 0.5,
        flipped=rng.random(n) < 0.5,
        pitch=rng.uniform(-3, 3, size=n),
        is_reset=is_reset,
        task=task,
        obs_names=OBS_NAMES,
    )


@pytest.mark.parametrize("is_reset", [False, True])
def test_step_round_trip_is_exact(is_reset):
    batch = make_step(is_reset=is_reset)
    back = decode_step(encode_step(batch))
    assert back.step_id == 41 and back.task == "bigleg" and back.is_reset is is_reset
    assert back.obs_names == OBS_NAMES and back.action_names == ("x", "y") and back.env_steps == 4096
    for name in (
        "obs",
        "final_obs",
        "action",
        "reward",
        "reward_parts",
        "terminated",
        "truncated",
        "flipped",
        "pitch",
    ):
        np.testing.assert_array_equal(getattr(back, name), getattr(batch, name), err_msg=name)


def test_step_message_is_self_describing():
    msg = encode_step(make_step(n=2))
    labels = [d.label for d in msg.layout.dim]
    assert labels[0] == "env" and labels[2] == "task=bigleg"
    columns = labels[1].split(",")
    assert columns[:4] == ["step", "env_steps", "reset", "reward"] and "flipped" in columns
    assert "obs.a" in columns and columns[-2:] == ["action.x", "action.y"]
    assert len(msg.data) == 2 * len(columns) == msg.layout.dim[0].stride


def test_action_round_trip():
    actions = np.random.default_rng(1).uniform(-1, 1, size=(5, 6))
    back = decode_action(encode_action(ActionBatch(7, actions)), num_envs=5, act_dim=6)
    assert back.step_id == 7
    np.testing.assert_array_equal(back.actions, actions)


def _with_value(msg: Float64MultiArray, index: int, value: float) -> Float64MultiArray:
    data = list(msg.data)
    data[index] = value
    msg.data = data
    return msg


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_step_values_are_rejected(bad):
    msg = _with_value(encode_step(make_step()), index=20, value=bad)
    with pytest.raises(MalformedRecord, match="NaN or Inf"):
        decode_step(msg)


def test_nan_action_is_rejected_with_its_env():
    actions = np.zeros((3, 6))
    actions[2, 4] = np.nan
    with pytest.raises(MalformedRecord, match=r"NaN or Inf.*\[2\]"):
        decode_action(encode_action(ActionBatch(0, actions)), num_envs=3, act_dim=6)


@pytest.mark.parametrize("shape", [(2, 6), (3, 5), (3, 7)])
def test_wrong_sized_action_is_rejected(shape):
    with pytest.raises(MalformedRecord, match="shape"):
        decode_action(encode_action(ActionBatch(0, np.zeros(shape))), num_envs=3, act_dim=6)


def test_data_length_must_match_layout():
    msg = encode_action(ActionBatch(0, np.zeros((3, 6))))
    msg.data = list(msg.data)[:-1]
    with pytest.raises(MalformedMessage, match="data has 20 values"):
        decode_action(msg, 3, 6)


def test_layout_must_be_env_by_columns():
    msg = Float64MultiArray(data=[0.0] * 4)
    msg.layout.dim = [MultiArrayDimension(label="x", size=4, stride=4)]
    with pytest.raises(MalformedMessage, match="expected layout"):
        decode_step(msg)


def test_step_ids_must_agree_across_rows():
    msg = encode_action(ActionBatch(5, np.zeros((2, 6))))
    msg = _with_value(msg, index=7, value=6.0)  # row 1's step column
    with pytest.raises(MalformedMessage, match="step"):
        decode_action(msg, 2, 6)


def test_missing_columns_are_named():
    msg = encode_table(("step", "reward"), np.zeros((2, 2)))
    with pytest.raises(MalformedMessage, match="step columns start"):
        decode_step(msg)
    with pytest.raises(MalformedMessage, match="action"):
        decode_action(msg, 2, 1)


def test_empty_batch_is_rejected():
    msg = encode_table(("step", "action.x"), np.zeros((0, 2)))
    with pytest.raises(MalformedMessage, match="no env rows"):
        decode_action(msg, 0, 1)


def test_decoded_table_matches_encoded():
    table = np.arange(12.0).reshape(3, 4)
    columns, back, task = decode_table(encode_table(("w", "x", "y", "z"), table, task="vanilla"))
    assert columns == ("w", "x", "y", "z") and task == "vanilla"
    np.testing.assert_array_equal(back, table)
