"""PolicyWeights <-> safetensors bytes <-> std_msgs/UInt8MultiArray (the /dpa/policy topic).

Why safetensors in a UInt8MultiArray: the format is self-describing (a JSON header names
every tensor with its dtype and shape, plus string metadata) and holds data only, so loading
it can never run code, unlike a pickle; the message is a standard one that every ROS tool,
rosbag2 and Foxglove carry as it is. A 2x64 policy is about 40 kB.

The metadata says which policy it is (`eval_index`, `env_steps`, `update`, `task`, `seed`)
and the format (`format`: "dpa-policy/1"). Decoding checks all of it and raises
`MalformedRecord` with the reason: a policy that cannot be decoded is skipped, not run.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from safetensors import SafetensorError
from safetensors.numpy import load as load_tensors
from safetensors.numpy import save as save_tensors

from dpa_msgs_py.records import MalformedRecord, PolicyWeights

FORMAT = "dpa-policy/1"
_INT_FIELDS = ("eval_index", "env_steps", "update", "seed")


def policy_to_bytes(weights: PolicyWeights) -> bytes:
    metadata = {"format": FORMAT, "task": weights.task, "final": str(int(weights.final))}
    metadata |= {k: str(getattr(weights, k)) for k in _INT_FIELDS}
    tensors = {name: np.asarray(t, order="C") for name, t in weights.tensors.items()}  # 0-d stays 0-d
    return save_tensors(tensors, metadata=metadata)


def _header_metadata(data: bytes) -> dict[str, str]:
    """The metadata of safetensors bytes (8-byte little-endian header length, then JSON)."""
    import json

    if len(data) < 8:
        raise MalformedRecord(f"policy of {len(data)} bytes: too short for safetensors")
    size = int.from_bytes(data[:8], "little")
    if size > len(data) - 8:
        raise MalformedRecord(f"policy header of {size} bytes in {len(data)} bytes")
    try:
        header = json.loads(data[8 : 8 + size])
    except (UnicodeDecodeError, ValueError) as err:
        raise MalformedRecord(f"policy header is not JSON: {err}") from None
    meta = header.get("__metadata__") if isinstance(header, dict) else None
    return meta if isinstance(meta, dict) else {}


def policy_from_bytes(data: bytes) -> PolicyWeights:
    meta = _header_metadata(data)
    if meta.get("format") != FORMAT:
        raise MalformedRecord(f"policy format {meta.get('format')!r}, expected {FORMAT!r}")
    try:
        tensors = load_tensors(data)
    except (SafetensorError, ValueError) as err:
        raise MalformedRecord(f"policy tensors do not load: {err}") from None
    try:
        ints = {k: int(meta[k]) for k in _INT_FIELDS}
    except (KeyError, ValueError):
        raise MalformedRecord(f"policy metadata lacks integer {list(_INT_FIELDS)}: {meta}") from None
    if not tensors or not all(np.all(np.isfinite(t)) for t in tensors.values()):
        raise MalformedRecord("policy has no tensors, or NaN / Inf in them")
    final = meta.get("final") == "1"  # absent from policies published before it was kept
    return PolicyWeights(**ints, task=meta.get("task", ""), tensors=tensors, final=final)


def encode_policy(weights: PolicyWeights) -> Any:
    from std_msgs.msg import UInt8MultiArray

    msg = UInt8MultiArray()
    msg.data = policy_to_bytes(weights)
    return msg


def decode_policy(msg: Any) -> PolicyWeights:
    """The policy in a UInt8MultiArray (rclpy's, or one rosbags read from a bag)."""
    data = msg.data
    return policy_from_bytes(data.tobytes() if hasattr(data, "tobytes") else bytes(data))
