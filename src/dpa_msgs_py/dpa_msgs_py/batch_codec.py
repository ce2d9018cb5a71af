"""StepBatch / ActionBatch <-> std_msgs/Float64MultiArray.

A batch is a table, one row per env. The message layout says what each column is:

    layout.dim[0]: label "env",                      size N, stride N*C
    layout.dim[1]: label "step,env_steps,reset,...", size C, stride C
    layout.dim[2]: label "task=bigleg",              size 1, stride 1   (step batches only)

so `ros2 topic echo /dpa/step` shows the column names next to the numbers, and any tool that
reads MultiArrayLayout can cut the table apart. Every row repeats the batch's step id in its
`step` column (the sim and the learner match actions to observations by it).
"""

from __future__ import annotations

import array
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from dpa_msgs_py.contract import check_task_name
from dpa_msgs_py.records import REWARD_PARTS, ActionBatch, MalformedRecord, StepBatch

ENV_DIM_LABEL = "env"
STEP_SCALAR_COLUMNS = (
    ("step", "env_steps", "reset", "reward")
    + tuple(f"reward.{p}" for p in REWARD_PARTS)
    + ("terminated", "truncated", "flipped", "pitch")
)


class MalformedMessage(MalformedRecord):
    """A message does not follow the contract's layout (sizes, labels, values)."""


def step_columns(obs_names: tuple[str, ...], action_names: tuple[str, ...]) -> tuple[str, ...]:
    return (
        STEP_SCALAR_COLUMNS
        + tuple(f"obs.{n}" for n in obs_names)
        + tuple(f"final_obs.{n}" for n in obs_names)
        + tuple(f"action.{n}" for n in action_names)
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
    data = array.array("d")
    data.frombytes(np.ascontiguousarray(table, dtype=np.float64).tobytes())
    msg.data = data
    return msg


@lru_cache(maxsize=64)
def _parse_columns(label: str) -> tuple[str, ...]:
    return tuple(label.split(","))


def decode_table(msg: Float64MultiArray) -> tuple[tuple[str, ...], np.ndarray, str]:
    """The column names, the (N, C) table (a read-only view) and the task label, if any."""
    dims = msg.layout.dim
    task = ""
    if len(dims) == 3 and dims[2].label.startswith(TASK_LABEL_PREFIX) and dims[2].size == 1:
        task = dims[2].label[len(TASK_LABEL_PREFIX) :]
        dims = dims[:2]
        try:  # a task names services, anchors and files: one that could not is no task
            check_task_name(task)
        except ValueError as err:
            raise MalformedMessage(str(err)[:200]) from None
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
        raise MalformedMessage(f"data has {len(msg.data)} values, layout needs {offset} + {rows} x {cols}")
    table = np.frombuffer(msg.data, dtype=np.float64, count=rows * cols, offset=8 * offset)
    return columns, table.reshape(rows, cols), task


def _block(columns: tuple[str, ...], prefix: str) -> tuple[slice, tuple[str, ...]]:
    """The contiguous run of columns `prefix.*` and their names without the prefix."""
    idx = [i for i, c in enumerate(columns) if c.startswith(prefix + ".")]
    if not idx or idx != list(range(idx[0], idx[0] + len(idx))):
        raise MalformedMessage(f"columns '{prefix}.*' are missing or not contiguous")
    return slice(idx[0], idx[-1] + 1), tuple(columns[i][len(prefix) + 1 :] for i in idx)


def _count(values: np.ndarray, name: str) -> int:
    """A column that repeats one non-negative whole number in every row."""
    if len(values) == 0:
        raise MalformedMessage("batch has no env rows")
    v = values[0]
    if not np.isfinite(v) or v < 0 or v != np.floor(v) or not np.all(values == v):
        raise MalformedMessage(f"'{name}' column is not one non-negative whole number: {values[:4]}")
    return int(v)


def _step_id(steps: np.ndarray) -> int:
    return _count(steps, "step")


def _uniform_flag(values: np.ndarray, name: str) -> bool:
    if not np.all(values == values[0]):
        raise MalformedMessage(f"'{name}' column differs between envs")
    return bool(values[0])


# --- StepBatch ------------------------------------------------------------------------------


@dataclass(frozen=True)
class _StepLayout:
    obs: slice
    final_obs: slice
    action: slice
    obs_names: tuple[str, ...]
    action_names: tuple[str, ...]


@lru_cache(maxsize=64)
def _step_layout(columns: tuple[str, ...]) -> _StepLayout:
    """Where obs, final_obs and action sit in a step table; checked once per distinct layout."""
    ns = len(STEP_SCALAR_COLUMNS)
    if columns[:ns] != STEP_SCALAR_COLUMNS:
        raise MalformedMessage(f"step columns start {columns[:ns]}, expected {STEP_SCALAR_COLUMNS}")
    obs_cols, obs_names = _block(columns, "obs")
    final_cols, final_names = _block(columns, "final_obs")
    act_cols, action_names = _block(columns, "action")
    if (
        final_names != obs_names
        or obs_cols.start != ns
        or final_cols.start != obs_cols.stop
        or act_cols.start != final_cols.stop
        or act_cols.stop != len(columns)
    ):
        raise MalformedMessage(
            "step columns must be the scalars, then obs.*, final_obs.* (same names), then action.*"
        )
    return _StepLayout(obs_cols, final_cols, act_cols, obs_names, action_names)


_COL = {name: i for i, name in enumerate(STEP_SCALAR_COLUMNS)}
_PARTS = slice(_COL["reward"] + 1, _COL["reward"] + 1 + len(REWARD_PARTS))


def encode_step(batch: StepBatch) -> Float64MultiArray:
    n, d = batch.obs.shape
    a = batch.action.shape[1]
    ns = len(STEP_SCALAR_COLUMNS)
    table = np.empty((n, ns + 2 * d + a))
    table[:, _COL["step"]] = batch.step_id
    table[:, _COL["env_steps"]] = batch.env_steps
    table[:, _COL["reset"]] = float(batch.is_reset)
    table[:, _COL["reward"]] = batch.reward
    table[:, _PARTS] = batch.reward_parts
    for name in ("terminated", "truncated", "flipped", "pitch"):
        table[:, _COL[name]] = getattr(batch, name)
    table[:, ns : ns + d] = batch.obs
    table[:, ns + d : ns + 2 * d] = batch.final_obs
    table[:, ns + 2 * d :] = batch.action
    action_names = batch.action_names or tuple(str(i) for i in range(a))
    return encode_table(step_columns(batch.obs_names, action_names), table, batch.task)


def decode_step(msg: Float64MultiArray) -> StepBatch:
    """Parse and validate a step message; raises MalformedRecord with the reason."""
    columns, view, task = decode_table(msg)
    layout = _step_layout(columns)
    table = view.copy()  # one copy; every field below is a view into it
    if not np.all(np.isfinite(table)):
        rows = sorted(set(np.argwhere(~np.isfinite(table))[:, 0].tolist()))
        raise MalformedMessage(f"step batch has NaN or Inf values (env rows {rows[:8]})")
    return StepBatch(
        step_id=_step_id(table[:, _COL["step"]]),
        obs=table[:, layout.obs],
        final_obs=table[:, layout.final_obs],
        action=table[:, layout.action],
        reward=table[:, _COL["reward"]],
        reward_parts=table[:, _PARTS],
        terminated=table[:, _COL["terminated"]] != 0,
        truncated=table[:, _COL["truncated"]] != 0,
        flipped=table[:, _COL["flipped"]] != 0,
        pitch=table[:, _COL["pitch"]],
        is_reset=_uniform_flag(table[:, _COL["reset"]], "reset"),
        task=task,
        env_steps=_count(table[:, _COL["env_steps"]], "env_steps"),
        obs_names=layout.obs_names,
        action_names=layout.action_names,
    )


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
    act_cols, names = _action_layout(columns)
    batch = ActionBatch(step_id=_step_id(table[:, 0]), actions=table[:, act_cols].copy(), action_names=names)
    batch.validate(num_envs, act_dim)
    return batch


@lru_cache(maxsize=64)
def _action_layout(columns: tuple[str, ...]) -> tuple[slice, tuple[str, ...]]:
    if columns[0] != "step":
        raise MalformedMessage(f"action columns must start with 'step', got {columns[0]!r}")
    act_cols, names = _block(columns, "action")
    if act_cols != slice(1, len(columns)):
        raise MalformedMessage("action columns must be 'step' then action.*")
    return act_cols, names
