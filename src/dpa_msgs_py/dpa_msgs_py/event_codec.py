"""Events and summaries <-> diagnostic_msgs/DiagnosticArray (one status per event).

`name` is the method or kind of event, `message` a one-line human summary, `values` the
machine-readable key/values. Typed records (EpisodeSummary, and the detectors' events) map
their dataclass fields to values with `record_values` / `record_from_values`.

Importing this module imports no ROS package: `encode_events` imports diagnostic_msgs when
called, and `decode_events` reads any object of the same shape (an rclpy message, or one that
rosbags deserialised from a bag), so the offline analysis decodes bags without ROS.
"""

from __future__ import annotations

import dataclasses
import math
import types
from typing import TYPE_CHECKING, Any, TypeVar, get_args, get_type_hints

from dpa_msgs_py.contract import check_task_name
from dpa_msgs_py.records import (
    FLIP,
    RECOVERY,
    EpisodeSummary,
    EvalResult,
    Event,
    FlipEvent,
    MalformedRecord,
    TaskChange,
    UpdateStats,
)

if TYPE_CHECKING:
    from builtin_interfaces.msg import Time
    from diagnostic_msgs.msg import DiagnosticArray

R = TypeVar("R")


def encode_events(events: list[Event], hardware_id: str, stamp: Time | None = None) -> DiagnosticArray:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    msg = DiagnosticArray()
    if stamp is not None:
        msg.header.stamp = stamp
    msg.status = [
        DiagnosticStatus(
            level=DiagnosticStatus.OK,
            name=e.name,
            message=e.message,
            hardware_id=hardware_id,
            values=[KeyValue(key=k, value=v) for k, v in e.values.items()],
        )
        for e in events
    ]
    return msg


def decode_events(msg: Any) -> list[Event]:
    """The events of a DiagnosticArray (any object with its fields: rclpy's, or rosbags')."""
    return [
        Event(name=s.name, message=s.message, values={kv.key: kv.value for kv in s.values})
        for s in msg.status
    ]


def _format(value: Any) -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return ""  # not measured (only Optional fields decode it)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return repr(value)  # round-trips exactly
    return str(value)


def _parse(text: str, kind: Any, key: str) -> Any:
    if isinstance(kind, types.UnionType):  # `float | None`: "" is None
        if text == "" and type(None) in get_args(kind):
            return None
        kind = next(k for k in get_args(kind) if k is not type(None))
    try:
        if kind is bool:
            if text not in ("true", "false"):
                raise ValueError(text)
            return text == "true"
        if kind is float:
            value = float(text)
            if not math.isfinite(value):
                raise ValueError(text)
            return value
        return kind(text)
    except ValueError:
        raise MalformedRecord(f"value of '{key}' is not a valid {kind.__name__}: {text!r}") from None


def record_values(record: Any) -> dict[str, str]:
    return {f.name: _format(getattr(record, f.name)) for f in dataclasses.fields(record)}


# The fields that name a task: empty (not known) or a task name (they name anchors and files).
TASK_FIELDS = ("task", "trained_task", "from_task", "to_task")


def record_from_values(cls: type[R], values: dict[str, str]) -> R:
    hints = get_type_hints(cls)
    missing = [f.name for f in dataclasses.fields(cls) if f.name not in values]
    if missing:
        raise MalformedRecord(f"{cls.__name__} is missing values {missing}")
    for name in TASK_FIELDS:
        if values.get(name) and name in hints:
            try:
                check_task_name(values[name])
            except ValueError as err:
                raise MalformedRecord(f"'{name}': {str(err)[:200]}") from None
    return cls(**{f.name: _parse(values[f.name], hints[f.name], f.name) for f in dataclasses.fields(cls)})


EPISODE_EVENT = "episode"


def episode_event(summary: EpisodeSummary) -> Event:
    flipped = f", flipped {summary.flip_steps} steps" if summary.flipped else ""
    message = (
        f"env {summary.env} on {summary.task}: return {summary.episode_return:.1f} "
        f"over {summary.length} steps{flipped}"
    )
    return Event(name=EPISODE_EVENT, message=message, values=record_values(summary))


def episode_from_event(event: Event) -> EpisodeSummary:
    if event.name != EPISODE_EVENT:
        raise MalformedRecord(f"status '{event.name}' is not an episode summary")
    return record_from_values(EpisodeSummary, event.values)


def task_change_event(change: TaskChange) -> Event:
    message = (
        f"{change.method}: {change.from_task} -> {change.to_task} at env-step {change.env_steps} "
        f"(score {change.score:.3g} > {change.threshold:.3g})"
    )
    return Event(name=change.method, message=message, values=record_values(change))


def task_change_from_event(event: Event) -> TaskChange:
    change = record_from_values(TaskChange, event.values)
    if change.method != event.name:
        raise MalformedRecord(f"status '{event.name}' carries method {change.method!r}")
    if not change.to_task:
        raise MalformedRecord("a task change to no task (to_task is empty)")
    return change


def flip_event(flip: FlipEvent) -> Event:
    if flip.kind == FLIP:
        message = (
            f"env {flip.env} flipped at env-step {flip.env_steps} on {flip.task} "
            f"(pitch {flip.pitch:+.2f} rad)"
        )
    else:
        message = f"env {flip.env} recovered at env-step {flip.env_steps} after {flip.steps} steps flipped"
    return Event(name=flip.kind, message=message, values=record_values(flip))


def flip_from_event(event: Event) -> FlipEvent:
    if event.name not in (FLIP, RECOVERY):
        raise MalformedRecord(f"status '{event.name}' is not a flip or recovery event")
    return record_from_values(FlipEvent, event.values)


UPDATE_STATS_EVENT = "ppo_update"


def update_stats_event(stats: UpdateStats) -> Event:
    message = f"update {stats.update} at {stats.env_steps} env-steps on {stats.task}"
    return Event(name=UPDATE_STATS_EVENT, message=message, values=record_values(stats))


def update_stats_from_event(event: Event) -> UpdateStats:
    if event.name != UPDATE_STATS_EVENT:
        raise MalformedRecord(f"status '{event.name}' is not a {UPDATE_STATS_EVENT}")
    return record_from_values(UpdateStats, event.values)


EVAL_EVENT = "eval"


def eval_result_event(result: EvalResult) -> Event:
    mode = "deterministic" if result.deterministic else "stochastic"
    message = (
        f"policy {result.eval_index} ({result.env_steps} env-steps on {result.trained_task}) on "
        f"{result.task}, {mode}: return {result.return_mean:.1f} +- {result.return_std:.1f} "
        f"over {result.episodes} episodes, {result.flipped_share:.0%} flipped"
    )
    return Event(name=EVAL_EVENT, message=message, values=record_values(result))


def eval_result_from_event(event: Event) -> EvalResult:
    if event.name != EVAL_EVENT:
        raise MalformedRecord(f"status '{event.name}' is not an {EVAL_EVENT} result")
    return record_from_values(EvalResult, event.values)
