"""PolicyWeights <-> safetensors bytes <-> std_msgs/UInt8MultiArray."""

import json

import numpy as np
import pytest

from dpa_msgs_py.policy_codec import decode_policy, encode_policy, policy_from_bytes, policy_to_bytes
from dpa_msgs_py.records import MalformedRecord, PolicyWeights


def weights() -> PolicyWeights:
    rng = np.random.default_rng(0)
    tensors = {
        "actor_mean.0.weight": rng.normal(size=(4, 3)).astype(np.float32),
        "obs_normalizer.mean": rng.normal(size=3),
        "obs_normalizer.clip": np.array(10.0),
    }
    return PolicyWeights(eval_index=3, env_steps=150_000, update=73, task="bigleg", seed=7, tensors=tensors)


def test_round_trip_is_exact_through_the_message():
    original = weights()
    back = decode_policy(encode_policy(original))
    assert (back.eval_index, back.env_steps, back.update, back.task, back.seed) == (
        3,
        150_000,
        73,
        "bigleg",
        7,
    )
    assert set(back.tensors) == set(original.tensors)
    for name, tensor in original.tensors.items():
        assert back.tensors[name].dtype == tensor.dtype and np.array_equal(back.tensors[name], tensor)


def _with_header(data: bytes, header: dict) -> bytes:
    size = int.from_bytes(data[:8], "little")
    text = json.dumps(header).encode()
    return len(text).to_bytes(8, "little") + text + data[8 + size :]


@pytest.mark.parametrize(
    "mangle, match",
    [
        (lambda b: b[:5], "too short"),
        (lambda b: b[:100], "header of"),
        (lambda b: b"\x05\x00\x00\x00\x00\x00\x00\x00{nope" + b[13:], "not JSON"),
        (lambda b: b"pickle" + b, "header of|not JSON"),
    ],
)
def test_broken_bytes_are_refused_with_the_reason(mangle, match):
    with pytest.raises(MalformedRecord, match=match):
        policy_from_bytes(mangle(policy_to_bytes(weights())))


def test_wrong_format_missing_metadata_and_nan_are_refused():
    data = policy_to_bytes(weights())
    header = json.loads(data[8 : 8 + int.from_bytes(data[:8], "little")])
    other = dict(header, __metadata__={**header["__metadata__"], "format": "torch-pickle"})
    with pytest.raises(MalformedRecord, match="format"):
        policy_from_bytes(_with_header(data, other))
    meta = dict(header["__metadata__"])
    del meta["seed"]
    with pytest.raises(MalformedRecord, match="lacks integer"):
        policy_from_bytes(_with_header(data, dict(header, __metadata__=meta)))
    bad = weights()
    bad.tensors["obs_normalizer.mean"][0] = np.nan
    with pytest.raises(MalformedRecord, match="NaN"):
        policy_from_bytes(policy_to_bytes(bad))
