"""Messages that break the contract, for every topic a DPA node reads: what the fuzz test
(tests/test_fuzz_nodes.py) and its soak (scripts/fuzz_soak.py) send.

`malformed(topic, good, rng)` takes a well-formed message of the topic and breaks it one way
of its type's: a table (Float64MultiArray) gets wrong sizes and layouts, bad labels, NaN and
Inf, huge and empty arrays; an event message (DiagnosticArray) missing, junk and duplicate
key-values, wrong names, task names that are no names, no status at all; a policy
(UInt8MultiArray) bytes that are not safetensors, or safetensors of the wrong shapes and
values. It returns the way (`kind`) and the message. Every message it makes is one the
topic's reader must refuse, so a node's count of malformed messages must equal the number
sent to it. `junk_events` makes event messages of anything at all, for the readers that
print whatever comes (`dpa events`).
"""

from __future__ import annotations

import array
import json
import random
import struct

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, UInt8MultiArray

from dpa_msgs_py import contract
from dpa_msgs_py.batch_codec import TASK_LABEL_PREFIX, decode_table, encode_step
from dpa_msgs_py.event_codec import TASK_FIELDS, encode_events, eval_result_event, task_change_event
from dpa_msgs_py.policy_codec import encode_policy
from dpa_msgs_py.records import REWARD_PARTS, EvalResult, PolicyWeights, StepBatch, TaskChange

BAD_TASK_NAMES = ("", "Big Leg", "../escape", "vanilla/../x", "tâche", "a" * 300, "1st", "x\ny", "task=")
JUNK_TEXT = ("", " ", "\u2603", "\U0001f980" * 50, "x" * 100_000, "\t\r\n", "%s%n{}", "\\", "'\"")
# Values no field of a record parses: not numbers, not finite, not true/false, too long
JUNK_VALUES = ("abc", "nan", "inf", "-inf", "1e999", "0x10", "9" * 5000, "True", "--1", "1,5")
HUGE_VALUES = 250_000  # 2 MB of float64 in a table: a message DDS must fragment


# --- tables: /dpa/step, /dpa/action -------------------------------------------------------------


def _table(
    columns: list[str], values: np.ndarray, dims_after: list[MultiArrayDimension]
) -> Float64MultiArray:
    """A table message whose layout says what `values` (rows x columns) is, whatever that is."""
    rows, cols = values.shape
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label="env", size=rows, stride=rows * cols),
        MultiArrayDimension(label=",".join(columns), size=cols, stride=cols),
        *dims_after,
    ]
    msg.data = array.array("d", np.ascontiguousarray(values, dtype=np.float64).ravel().tobytes())
    return msg


def _cells(msg: Float64MultiArray) -> array.array:
    return array.array("d", msg.data)


def malformed_table(good: Float64MultiArray, rng: random.Random) -> tuple[str, Float64MultiArray]:
    """`good` (a step or action table) broken one way; every way breaks the layout or the values
    (a shape the reader does not expect: `wrong_shape_table`)."""
    columns, table, task = decode_table(good)
    columns, table = list(columns), np.array(table)
    extra = [MultiArrayDimension(label=TASK_LABEL_PREFIX + task, size=1, stride=1)] if task else []
    rows, cols = table.shape
    kind = rng.choice(
        [
            "no_rows",
            "short_data",
            "long_data",
            "huge_data",
            "nan",
            "inf",
            "no_layout",
            "env_label",
            "column_labels",
            "column_count",
            "extra_dim",
            "task_label",
            "step_column",
            "data_offset",
        ]
    )
    if kind == "no_rows":
        return kind, _table(columns, np.empty((0, cols)), extra)
    if kind in ("short_data", "long_data", "huge_data"):
        msg = _table(columns, table, extra)
        cells = _cells(msg)
        if kind == "short_data":
            del cells[rng.randrange(len(cells)) :]
        else:
            more = HUGE_VALUES if kind == "huge_data" else rng.randint(1, 3 * cols)
            cells.extend(np.random.default_rng(rng.randrange(2**32)).normal(size=more).tolist())
        msg.data = cells
        return kind, msg
    if kind in ("nan", "inf"):
        bad = np.nan if kind == "nan" else rng.choice([np.inf, -np.inf])
        table[rng.randrange(rows), rng.randrange(cols)] = bad
        return kind, _table(columns, table, extra)
    msg = _table(columns, table, extra)
    if kind == "no_layout":
        msg.layout.dim = []
    elif kind == "env_label":
        msg.layout.dim[0].label = rng.choice(["", "envs", "row", *JUNK_TEXT[2:4]])
    elif kind == "column_labels":  # as many names, none the contract's
        msg.layout.dim[1].label = ",".join(f"{rng.choice(JUNK_TEXT[:4])}{i}" for i in range(cols))
    elif kind == "column_count":
        msg.layout.dim[1].size = cols + rng.choice([-1, 1, 1000])
    elif kind == "extra_dim":
        msg.layout.dim.append(MultiArrayDimension(label=rng.choice(["", "time", "task"]), size=1, stride=1))
    elif kind == "task_label":
        label = MultiArrayDimension(label=TASK_LABEL_PREFIX + rng.choice(BAD_TASK_NAMES), size=1, stride=1)
        msg.layout.dim[2:] = [label]
    elif kind == "step_column":  # the step id: negative, fractional, or not the same in every row
        table[:, 0] = rng.choice([-1.0, 0.5, 2.0**80 + 0.5]) if rows < 2 else table[:, 0] + np.arange(rows)
        msg = _table(columns, table, extra)
    elif kind == "data_offset":
        msg.layout.data_offset = rng.randint(1, 64)
    return kind, msg


def wrong_shape_table(good: Float64MultiArray, rng: random.Random) -> tuple[str, Float64MultiArray]:
    """`good` with its layout kept whole but of another shape (more or fewer envs, a missing
    action column, 5,000 envs): refused by a reader that knows the shape to expect."""
    columns, table, task = decode_table(good)
    columns, table = list(columns), np.array(table)
    extra = [MultiArrayDimension(label=TASK_LABEL_PREFIX + task, size=1, stride=1)] if task else []
    kind = rng.choice(["fewer_rows", "more_rows", "huge_rows", "missing_action"])
    if kind == "fewer_rows" and len(table) > 1:
        table = table[: rng.randrange(1, len(table))]
    elif kind in ("fewer_rows", "more_rows"):
        table = np.concatenate([table, table[: rng.randint(1, len(table))]])
    elif kind == "huge_rows":
        table = np.repeat(table[:1], 5000, axis=0)
    else:
        last = max(i for i, c in enumerate(columns) if c.startswith("action."))
        del columns[last]
        table = np.delete(table, last, axis=1)
    return kind, _table(columns, table, extra)


# --- events: /dpa/eval, /dpa/task_change, /dpa/flip, ... -----------------------------------------


def _status(name: str, message: str, values: list[tuple[str, str]]) -> DiagnosticStatus:
    kvs = [KeyValue(key=k, value=v) for k, v in values]
    return DiagnosticStatus(
        level=DiagnosticStatus.OK, name=name, message=message, hardware_id="fuzz", values=kvs
    )


def _broken_status(good: DiagnosticStatus, rng: random.Random, huge: bool) -> tuple[str, DiagnosticStatus]:
    """One status of `good`'s kind that no decoder takes (`huge`: perhaps with a 100 kB value),
    and how it was broken."""
    values = [(kv.key, kv.value) for kv in good.values]
    parsed = [i for i, (_, v) in enumerate(values) if _parses(v)]  # numbers and flags
    tasks = [i for i, (k, v) in enumerate(values) if k in TASK_FIELDS]
    kinds = ["wrong_name", "missing_key"] + ["bad_task"] * bool(tasks)
    if parsed:  # junk where a number or a flag must be
        kinds += ["junk_value", "duplicate_key", "junk_keys_and_value"] + ["huge_value"] * huge
    kind = rng.choice(kinds)
    name = good.name
    if kind == "wrong_name":
        name = rng.choice(["", f"{good.name}_", good.name.upper(), *JUNK_TEXT[2:5]])
    elif kind == "missing_key":
        del values[rng.randrange(len(values))]
    elif kind == "bad_task":
        i = rng.choice(tasks)
        values[i] = (values[i][0], rng.choice(BAD_TASK_NAMES[1:]))  # "" is "no task": allowed
    else:
        i = rng.choice(parsed)
        junk = "x" * 100_000 if kind == "huge_value" else rng.choice(JUNK_VALUES)
        if kind == "duplicate_key":  # the key twice, the last value junk (a dict keeps the last)
            values.append((values[i][0], junk))
        else:
            values[i] = (values[i][0], junk)
        if kind == "junk_keys_and_value":
            for _ in range(rng.randint(1, 50)):
                values.insert(
                    rng.randrange(len(values) + 1), (rng.choice(JUNK_TEXT[:5]), rng.choice(JUNK_TEXT[:5]))
                )
    return kind, _status(name, rng.choice(JUNK_TEXT[:4]), values)


def _parses(value: str) -> bool:
    if value in ("true", "false"):
        return True
    try:
        float(value)
    except ValueError:
        return False
    return True


def malformed_events(good: DiagnosticArray, rng: random.Random) -> tuple[str, DiagnosticArray]:
    """`good` (one or more statuses its reader decodes) broken: no status at all, one broken
    status, or many broken ones (each reader counts a message once)."""
    msg = DiagnosticArray(header=good.header)
    shape = rng.choice(["no_status", "one", "many"])
    if shape == "no_status":
        return shape, msg
    kinds = []
    for _ in range(1 if shape == "one" else rng.randint(2, 200)):
        kind, status = _broken_status(rng.choice(good.status), rng, huge=shape == "one")
        kinds.append(kind)
        msg.status.append(status)
    return (kinds[0] if shape == "one" else f"{len(kinds)}_broken"), msg


def junk_events(rng: random.Random) -> DiagnosticArray:
    """An event message of anything at all: 0 to 20 statuses of junk names, messages and
    key-values (what a reader that only prints must still print, line for line)."""
    msg = DiagnosticArray()
    for _ in range(rng.randint(0, 20)):
        values = [
            (rng.choice(JUNK_TEXT[:6]), rng.choice((*JUNK_TEXT[:6], *JUNK_VALUES)))
            for _ in range(rng.randint(0, 30))
        ]
        level = rng.choice([DiagnosticStatus.OK, DiagnosticStatus.ERROR, bytes([rng.randrange(256)])])
        status = _status(rng.choice(JUNK_TEXT[:6]), rng.choice(JUNK_TEXT), values)
        status.level = level
        msg.status.append(status)
    return msg


# --- policies: /dpa/policy ----------------------------------------------------------------------


def _policy_bytes(msg: UInt8MultiArray) -> bytes:
    data = msg.data
    return data.tobytes() if hasattr(data, "tobytes") else bytes(data)


def _bytes_message(data: bytes) -> UInt8MultiArray:
    msg = UInt8MultiArray()
    msg.data = data
    return msg


def _safetensors(header: dict, tensors: dict[str, np.ndarray]) -> bytes:
    """Safetensors bytes written by hand, so they can say anything (shapes, offsets, dtypes)."""
    offset, blobs = 0, []
    header = dict(header)
    for name, t in tensors.items():
        blob = np.ascontiguousarray(t, dtype="<f4").tobytes()
        header[name] = {"dtype": "F32", "shape": list(t.shape), "data_offsets": [offset, offset + len(blob)]}
        offset += len(blob)
        blobs.append(blob)
    text = json.dumps(header).encode()
    return struct.pack("<Q", len(text)) + text + b"".join(blobs)


def malformed_policy(good: UInt8MultiArray, rng: random.Random) -> tuple[str, UInt8MultiArray]:
    """`good` (a policy the evaluator scores) broken: bytes that are not safetensors, or
    safetensors with the wrong metadata, tensors of the wrong shapes, NaN and Inf, a
    normaliser that makes NaN actions, another robot's policy."""
    from safetensors.numpy import load

    raw = _policy_bytes(good)
    size = struct.unpack("<Q", raw[:8])[0]
    meta = json.loads(raw[8 : 8 + size])["__metadata__"]
    tensors = {k: np.array(v, dtype=np.float32) for k, v in load(raw).items()}
    noise = np.random.default_rng(rng.randrange(2**32))
    kind = rng.choice(
        [
            "empty",
            "short",
            "random_bytes",
            "header_too_long",
            "header_not_json",
            "header_a_list",
            "no_format",
            "wrong_format",
            "metadata_not_int",
            "negative_seed",
            "truncated",
            "nan_tensor",
            "inf_tensor",
            "missing_tensor",
            "extra_tensor",
            "one_tensor_reshaped",
            "scalar_weight",
            "other_robot",
            "negative_variance",
            "offsets_outside",
        ]
    )
    if kind == "empty":
        return kind, _bytes_message(b"")
    if kind == "short":
        return kind, _bytes_message(noise.bytes(rng.randint(1, 7)))
    if kind == "random_bytes":
        return kind, _bytes_message(noise.bytes(rng.choice([64, 4096, 2_000_000])))
    if kind == "header_too_long":
        return kind, _bytes_message(struct.pack("<Q", len(raw)) + raw[8:])
    if kind == "header_not_json":
        junk = noise.bytes(size)
        return kind, _bytes_message(raw[:8] + junk + raw[8 + size :])
    if kind == "header_a_list":
        text = b"[1, 2, 3]"
        return kind, _bytes_message(struct.pack("<Q", len(text)) + text)
    if kind == "truncated":
        return kind, _bytes_message(raw[: rng.randrange(8 + size + 1, len(raw))])
    if kind == "offsets_outside":  # a header whose tensors lie beyond the bytes
        header = json.loads(raw[8 : 8 + size])
        name = rng.choice([k for k in header if k != "__metadata__"])
        header[name]["data_offsets"][1] += 10**9
        text = json.dumps(header).encode()
        return kind, _bytes_message(struct.pack("<Q", len(text)) + text + raw[8 + size :])
    meta = dict(meta)
    if kind == "no_format":
        del meta["format"]
    elif kind == "wrong_format":
        meta["format"] = rng.choice(["dpa-policy/0", "pickle", ""])
    elif kind == "metadata_not_int":
        meta[rng.choice(["eval_index", "env_steps", "update", "seed"])] = rng.choice(JUNK_VALUES)
    elif kind == "negative_seed":
        meta["seed"] = "-1"
    name = rng.choice(sorted(tensors))
    if kind in ("nan_tensor", "inf_tensor"):
        tensors[name].flat[rng.randrange(tensors[name].size)] = np.nan if kind == "nan_tensor" else np.inf
    elif kind == "missing_tensor":
        del tensors[name]
    elif kind == "extra_tensor":
        tensors[rng.choice(["actor_mean.9.weight", "critic.0.bias2", "junk"])] = noise.normal(size=(3, 3))
    elif kind == "one_tensor_reshaped":
        t = tensors[name]
        tensors[name] = noise.normal(
            size=tuple(d + rng.choice([-1, 1]) if d > 1 else d + 1 for d in t.shape) or (2,)
        )
    elif kind == "scalar_weight":
        tensors["actor_mean.0.weight"] = np.array(1.0, dtype=np.float32)
    elif kind == "other_robot":  # a whole policy, for 11 observations and 3 actions (a hopper's)
        tensors = _resized_policy(tensors, obs_dim=11, act_dim=3, noise=noise)
    elif kind == "negative_variance":
        var = [k for k in tensors if k.startswith("obs_normalizer.") and "var" in k]
        tensors[var[0] if var else name] = -np.abs(tensors[var[0] if var else name]) - 1.0
    return kind, _bytes_message(_safetensors({"__metadata__": meta}, tensors))


def _resized_policy(
    tensors: dict[str, np.ndarray], obs_dim: int, act_dim: int, noise
) -> dict[str, np.ndarray]:
    """The same network for other observation and action widths (every tensor consistent)."""
    old_obs = tensors["actor_mean.0.weight"].shape[1]
    out = {}
    for name, t in tensors.items():
        shape = [
            obs_dim if d == old_obs and ("obs_normalizer" in name or name.endswith(".0.weight")) else d
            for d in t.shape
        ]
        out[name] = noise.normal(size=shape).astype(np.float32) if shape != list(t.shape) else t
    last = max(
        (k for k in out if k.startswith("actor_mean.") and k.endswith(".weight")),
        key=lambda k: int(k.split(".")[1]),
    )
    out[last] = noise.normal(size=(act_dim, out[last].shape[1])).astype(np.float32)
    out[last.replace(".weight", ".bias")] = np.zeros(act_dim, np.float32)
    out["actor_log_std"] = np.zeros(act_dim, np.float32)
    return out


# --- well-formed examples, to break -------------------------------------------------------------


def still_batch(step_id: int, envs: int = 2, **fields) -> StepBatch:
    """A step batch of `envs` cheetahs at rest on vanilla; `fields` replace any of its fields."""
    zeros = np.zeros((envs, 17))
    values = dict(
        step_id=step_id,
        obs=zeros,
        final_obs=zeros,
        action=np.zeros((envs, 6)),
        reward=np.zeros(envs),
        reward_parts=np.zeros((envs, len(REWARD_PARTS))),
        terminated=np.zeros(envs, bool),
        truncated=np.zeros(envs, bool),
        flipped=np.zeros(envs, bool),
        pitch=np.zeros(envs),
        task="vanilla",
        env_steps=envs * step_id,
        obs_names=tuple(f"o{i}" for i in range(17)),
        action_names=tuple(f"a{i}" for i in range(6)),
    )
    return StepBatch(**(values | fields))


def example_step(step_id: int, envs: int = 2) -> Float64MultiArray:
    """A step batch of `envs` cheetahs at rest on vanilla (what a reader takes), as its message."""
    return encode_step(still_batch(step_id, envs))


def example_eval() -> DiagnosticArray:
    result = EvalResult(3, 2048, 4, "vanilla", "bigleg", True, 2, 10.0, 1.0, 9.0, 11.0, 9.5, 0.0)
    return encode_events([eval_result_event(result)], "example")


def example_task_change(method: str = "dynamics") -> DiagnosticArray:
    return encode_events(
        [task_change_event(TaskChange(method, 100, 50, "task_0", "task_1", 2.0, 1.0))], "example"
    )


def example_policy(eval_index: int = 0, obs_dim: int = 17, act_dim: int = 6) -> UInt8MultiArray:
    """A small policy (one hidden layer of 8) that an evaluator of cheetahs scores."""
    from dpa_learner.policy import ActorCritic

    policy = ActorCritic(obs_dim, act_dim, [8], seed=eval_index)
    tensors = {k: v.detach().numpy().copy() for k, v in policy.state_dict().items()}
    return encode_policy(
        PolicyWeights(eval_index, 1000 * (eval_index + 1), eval_index, "vanilla", 1, tensors)
    )


# --- by topic ------------------------------------------------------------------------------------

_BY_TYPE = {
    contract.TABLE_TYPE: malformed_table,
    contract.DIAGNOSTICS_TYPE: malformed_events,
    contract.BYTES_TYPE: malformed_policy,
}


def malformed(topic: contract.Topic, good, rng: random.Random) -> tuple[str, object]:
    """`good` (a well-formed message of `topic`) broken one way of its type's: (kind, message).
    KeyError for a topic of a type no maker here breaks: a new type needs one."""
    return _BY_TYPE[topic.type_name](good, rng)
