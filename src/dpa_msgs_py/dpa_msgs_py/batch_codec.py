"""StepBatch / ActionBatch <-> std_msgs/Float64MultiArray.

A batch is a table, one row per env. The message layout says what each column is:

    layout.dim[0]: label "env",                      size N, stride N*C
    layout.dim[1]: label "step,reset,reward,...",    size C, stride C
    layout.dim[2]: label "task=bigleg",              size 1, stride 1   (step batches only)

so `ros2 topic echo /dpa/step` shows the column names next to the numbers, and any tool that
reads MultiArrayLayout can cut the table apart. Every row repeats the batch's step id in its
`step` column (the sim and the learner match actions to observations by it).
"""

from __future__ import annotations

import array
from functools import lru_cache

import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from dpa_msgs_py.records import REWARD_PARTS, ActionBatch, MalformedRecord, StepBatch

ENV_DIM_LABEL = "env"
STEP_SCALAR_COLUMNS = (
    ("step", "reset", "reward")
    + tuple(f"reward.{p}" for p in REWARD_PARTS)
    + ("terminated", "truncated", "flipped", "pitch")
)


class MalformedMessage(MalformedRecord):
    """A message does not follow the contract's layout (sizes, labels, values)."""


def step_columns(obs_names: tuple[str, ...]) -> tuple[str, ...]:
    return (
        STEP_SCALAR_COLUMNS
        + tuple(f"obs.{n}" for n in obs_names)
        + tuple(f"final_obs.{n}" for n in obs_names)
    )


def action_columns(action_names: tuple[str, ...]) -> tuple[str, ...]:
    return ("step",) + tuple(f"action.{n}" for n in action_names)


# --- the table layer: columns + (N, C) float array <-> Float64MultiArray -------------------

TASK_LABEL_PREFIX = "task="


def encode_table(columns: tuple[str, ...], table: np.ndarray, task: str = "") -> Float64MultiArray:
    rows, cols = table.shape
    if cols != len(columns):
        raise MalformedRecord(f"{cols} table columns for {len(columns)} labels")
    msg = Float64MultiArray()
    msg.layout.dim = [
        MultiArrayDimension(label=ENV_DIM_LABEL, size=rows, stride=rows * cols),
        MultiArrayDimension(label=",".join(columns), size=cols, stride=cols),
    ]
    if task:  # a size-1 dimension whose label names the task: readable, and layout-neutral
        msg.layout.dim.append(MultiArrayDimension(label=TASK_LABEL_PREFIX + task, size=1, stride=1))
    msg.layout.data_offset = 0
    # array.array is rclpy's fast path for float64[] fields (no per-element conversion).
    msg.data = array.array("d", np.ascontiguousarray(table, dtype=np.float64).tobytes())
    return msg


@lru_cache(maxsize=64)
def _parse_columns(label: str) -> tuple[str, ...]:
    return tuple(label.split(","))


def decode_table(msg: Float64MultiArray) -> tuple[tuple[str, ...], np.ndarray, str]:
    """The column names, the (N, C) table (a read-only view) and the task label, if any."""
    dims = msg.layout.dim
    task = ""
    if len(dims) == 3 and dims[2].label.startswith(TASK_LABEL_PREFIX) and dims[2].size == 1:
        task = dims[2].label[len(TASK_LABEL_PREFIX):]
        dims = dims[:2]
    if len(dims) != 2 or dims[0].label != ENV_DIM_LABEL:
        raise MalformedMessage(
            f"expected layout [{ENV_DIM_LABEL}, columns(, {TASK_LABEL_PREFIX}<name>)], got "
            f"{[(d.label[:20], d.size) for d in msg.layout.dim]}"
        )
    rows, cols = dims[0].size, dims[1].size
    columns = _parse_columns(dims[1].label)
    if len(columns) != cols:
        raise MalformedMessage(f"layout names {len(columns)} columns but says size {cols}")
    offset = msg.layout.data_offset
    if len(msg.data) != offset + rows * cols:
        raise MalformedMessage(
            f"data has {len(msg.data)} values, layout needs {offset} + {rows} x {cols}"
        )
    table = np.frombuffer(msg.data, dtype=np.float64, count=rows * cols, offset=8 * offset)
    return columns, table.reshape(rows, cols), task


def _block(columns: tuple[str, ...], prefix: str) -> tuple[slice, tuple[str, ...]]:
    """The contiguous run of columns `prefix.*` and their names without the prefix."""
    idx = [i for i, c in enumerate(columns) if c.startswith(prefix + ".")]
    if not idx or idx != list(range(idx[0], idx[0] + len(idx))):
        raise MalformedMessage(f"columns '{prefix}.*' are missing or not contiguous")
    return slice(idx[0], idx[-1] + 1), tuple(columns[i][len(prefix) + 1:] for i in idx)


def _step_id(columns: tuple[str, ...], table: np.ndarray) -> int:
    if "step" not in columns:
        raise MalformedMessage("no 'step' column")
    steps = table[:, columns.index("step")]
    if len(steps) == 0:
        raise MalformedMessage("batch has no env rows")
    if not np.all(steps == steps[0]) or not np.isfinite(steps[0]) or steps[0] < 0:
        raise MalformedMessage(f"'step' column is not one non-negative id: {steps[:4]}")
    return int(steps[0])


# --- StepBatch ------------------------------------------------------------------------------

def encode_step(batch: StepBatch) -> Float64MultiArray:
    n = batch.num_envs
    scalars = np.column_stack(
        [
            np.full(n, batch.step_id, dtype=np.float64),
            np.full(n, float(batch.is_reset)),
            batch.reward,
            batch.reward_parts,
            batch.terminated,
            batch.truncated,
            batch.flipped,
            batch.pitch,
        ]
    )
    table = np.hstack([scalars, batch.obs, batch.final_obs])
    return encode_table(step_columns(batch.obs_names), table, batch.task)


def decode_step(msg: Float64MultiArray) -> StepBatch:
    """Parse and validate a step message; raises MalformedRecord with the reason."""
    columns, table, task = decode_table(msg)
    ns = len(STEP_SCALAR_COLUMNS)
    if columns[:ns] != STEP_SCALAR_COLUMNS:
        raise MalformedMessage(f"step columns start {columns[:ns]}, expected {STEP_SCALAR_COLUMNS}")
    obs_cols, obs_names = _block(columns, "obs")
    final_cols, final_names = _block(columns, "final_obs")
    if final_names != obs_names:
        raise MalformedMessage("obs and final_obs columns differ")
    col = {name: table[:, i] for i, name in enumerate(STEP_SCALAR_COLUMNS)}
    parts = table[:, 3:3 + len(REWARD_PARTS)]
    reset = col["reset"]
    batch = StepBatch(
        step_id=_step_id(columns, table),
        obs=table[:, obs_cols].copy(),
        final_obs=table[:, final_cols].copy(),
        reward=col["reward"].copy(),
        reward_parts=parts.copy(),
        terminated=col["terminated"] != 0,
        truncated=col["truncated"] != 0,
        flipped=col["flipped"] != 0,
        pitch=col["pitch"].copy(),
        is_reset=bool(reset[0]),
        task=task,
        obs_names=obs_names,
    )
    if not np.all(reset == reset[0]):
        raise MalformedMessage("'reset' column differs between envs")
    batch.validate()
    return batch


# --- ActionBatch ----------------------------------------------------------------------------

def encode_action(batch: ActionBatch) -> Float64MultiArray:
    n, act_dim = batch.actions.shape
    names = batch.action_names or tuple(str(i) for i in range(act_dim))
    table = np.column_stack([np.full(n, batch.step_id, dtype=np.float64), batch.actions])
    return encode_table(action_columns(names), table)


def decode_action(msg: Float64MultiArray, num_envs: int, act_dim: int) -> ActionBatch:
    """Parse an action message and check it fits N envs x act_dim, all finite.

    Raises MalformedRecord (MalformedMessage for layout errors) with the reason."""
    columns, table, _ = decode_table(msg)
    act_cols, names = _block(columns, "action")
    batch = ActionBatch(
        step_id=_step_id(columns, table), actions=table[:, act_cols].copy(), action_names=names
    )
    batch.validate(num_envs, act_dim)
    return batch
