"""Typed configuration: dataclasses <-> ROS parameters and ROS parameter YAML files.

Each node's configuration is a dataclass whose fields carry a help text (`option`). The same
class is filled from a ROS parameter file (`config/*.yaml`, `node: ros__parameters: ...`)
both by a node (`declare_parameters`, so `--ros-args --params-file` and `ros2 param` work)
and by ROS-free code (`load_params`). Nested dataclasses become dotted parameter names.
"""

from __future__ import annotations

import copy
import dataclasses
import typing
from pathlib import Path
from typing import Any, TypeVar

import yaml

C = TypeVar("C")


class ConfigError(ValueError):
    """A configuration file or parameter has an unknown name or a value of the wrong type."""


MAX_PERIOD_S = 1e6  # rclpy's timers count nanoseconds in 64 bits: 1e308 s overflows there


def check_period(name: str, seconds: float) -> None:
    """A timer's period in seconds: > 0, finite, at most MAX_PERIOD_S (ValueError otherwise)."""
    if not 0 < seconds <= MAX_PERIOD_S:  # also refuses NaN and inf
        raise ValueError(f"{name} must be > 0 and at most {MAX_PERIOD_S:g} s, got {seconds}")


_NO_BEFORE = object()


def option(default: Any, help: str, before: Any = _NO_BEFORE) -> Any:
    """A config field with its description (shown by `ros2 param describe`). `before`: for an
    option added with a default that changes what a run computes, the value that every run made
    before the option existed behaved as (their saved configs lack it: `as_before`)."""
    metadata = {"help": help} if before is _NO_BEFORE else {"help": help, "before": before}
    if isinstance(default, list) or dataclasses.is_dataclass(default):  # mutable: copy per instance
        return dataclasses.field(default_factory=lambda: copy.deepcopy(default), metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def as_before(cls: type) -> dict[str, Any]:
    """The dotted options of `cls` that have a `before` value, and those values: what a saved
    config that lacks them ran (not the default)."""
    out: dict[str, Any] = {}
    for f in dataclasses.fields(cls):
        kind = typing.get_type_hints(cls)[f.name]
        if dataclasses.is_dataclass(kind):
            out.update({f"{f.name}.{k}": v for k, v in as_before(kind).items()})
        elif "before" in f.metadata:
            out[f.name] = f.metadata["before"]
    return out


@dataclasses.dataclass(frozen=True)
class Param:
    name: str  # dotted name, e.g. "flip.terminate_on_flip"
    kind: Any  # int, float, bool, str, or list[str] / list[float] / list[int]
    help: str


def params_of(cls: type) -> list[Param]:
    out: list[Param] = []
    hints = typing.get_type_hints(cls)
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        if dataclasses.is_dataclass(kind):
            out += [dataclasses.replace(p, name=f"{f.name}.{p.name}") for p in params_of(kind)]
        else:
            out.append(Param(f.name, kind, f.metadata.get("help", "")))
    return out


def to_flat(config: Any) -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for f in dataclasses.fields(config):
        value = getattr(config, f.name)
        if dataclasses.is_dataclass(value):
            flat.update({f"{f.name}.{k}": v for k, v in to_flat(value).items()})
        else:
            flat[f.name] = value
    return flat


def _coerce(name: str, kind: Any, value: Any) -> Any:
    def bad() -> ConfigError:
        return ConfigError(f"parameter '{name}' must be {getattr(kind, '__name__', kind)}, got {value!r}")

    if typing.get_origin(kind) is list:
        (item,) = typing.get_args(kind)
        if not isinstance(value, (list, tuple)):
            raise bad()
        return [_coerce(f"{name}[{i}]", item, v) for i, v in enumerate(value)]
    if kind is bool:
        if not isinstance(value, bool):
            raise bad()
        return value
    if kind is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise bad()
        if value != value:  # NaN is no setting: every comparison with it is False
            raise ConfigError(f"parameter '{name}' is NaN: give a number")
        return float(value)
    if kind is int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise bad()
        return value
    if kind is str:
        if not isinstance(value, str):
            raise bad()
        return value
    raise ConfigError(f"parameter '{name}' has unsupported type {kind}")


def from_flat(cls: type[C], flat: dict[str, Any], base: C | None = None) -> C:
    """Build `cls` from dotted names, starting from `base` (or the defaults)."""
    params = {p.name: p for p in params_of(cls)}
    unknown = sorted(set(flat) - set(params))
    if unknown:
        raise ConfigError(f"unknown parameters for {cls.__name__}: {unknown}; known: {sorted(params)}")
    values = to_flat(base if base is not None else cls())
    values.update({k: _coerce(k, params[k].kind, v) for k, v in flat.items()})
    return _build(cls, values, "")


def from_assignments(cls: type[C], assignments: list[str], base: C | None = None) -> C:
    """Build `cls` from command-line `NAME=VALUE` items (`--set rise_z=-.inf`), each value read
    as YAML reads it (false, [v_rootx], 3.5, -.inf), starting from `base` (or the defaults).
    Raises ConfigError for an item without `=`, an unknown name or a value of the wrong type."""
    flat: dict[str, Any] = {}
    for item in assignments:
        name, sep, text = item.partition("=")
        if not sep or not name:
            raise ConfigError(f"expected NAME=VALUE, got {item!r}")
        try:
            flat[name] = yaml.safe_load(text)
        except yaml.YAMLError as exc:
            raise ConfigError(f"the value of {name!r} is not YAML: {text!r} ({exc})") from exc
    return from_flat(cls, flat, base=base)


def _build(cls: type, values: dict[str, Any], prefix: str) -> Any:
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        kind = hints[f.name]
        if dataclasses.is_dataclass(kind):
            kwargs[f.name] = _build(kind, values, f"{prefix}{f.name}.")
        else:
            kwargs[f.name] = values[f"{prefix}{f.name}"]
    return cls(**kwargs)


def nest(flat: dict[str, Any]) -> dict[str, Any]:
    """Dotted names -> the nested mapping a ROS parameter file holds (the inverse of reading one)."""
    tree: dict[str, Any] = {}
    for name, value in flat.items():
        *parents, leaf = name.split(".")
        node = tree
        for parent in parents:
            node = node.setdefault(parent, {})
        node[leaf] = value
    return tree


def _flatten_yaml(tree: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in tree.items():
        if isinstance(value, dict):
            flat.update(_flatten_yaml(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = value
    return flat


def read_params_file(path: str | Path, node_name: str) -> dict[str, Any]:
    """The dotted parameters for `node_name` in a ROS parameter YAML file ('/**' applies too)."""
    return section_params(read_params_doc(path), node_name, str(path))


def read_params_doc(path: str | Path) -> dict[str, Any]:
    """A ROS parameter YAML file as its mapping of sections (node names)."""
    try:
        with open(path, encoding="utf-8") as f:
            doc = yaml.safe_load(f) or {}
    except (OSError, yaml.YAMLError) as err:
        raise ConfigError(f"cannot read parameter file {path}: {err}") from err
    if not isinstance(doc, dict):
        raise ConfigError(f"{path}: expected a mapping of node names")
    return doc


def section_params(doc: dict[str, Any], node_name: str, source: str) -> dict[str, Any]:
    """The dotted parameters for `node_name` in a parameter file's mapping ('/**' applies too)."""
    flat: dict[str, Any] = {}
    for key in ("/**", node_name, f"/{node_name}"):
        section = doc.get(key)
        if section is None:
            continue
        if not isinstance(section, dict) or not isinstance(section.get("ros__parameters"), dict):
            raise ConfigError(f"{source}: '{key}' needs a 'ros__parameters' mapping")
        flat.update(_flatten_yaml(section["ros__parameters"]))
    return flat


def load_params(cls: type[C], path: str | Path | None, node_name: str) -> C:
    """`cls` with the defaults overridden by `node_name`'s section of a parameter file."""
    if path is None:
        return cls()
    try:
        return from_flat(cls, read_params_file(path, node_name))
    except ConfigError as err:
        raise ConfigError(f"{path}: {err}") from None


def declare_parameters(node: Any, cls: type[C]) -> C:
    """Declare every field of `cls` on an rclpy node and return the resulting config."""
    from rcl_interfaces.msg import ParameterDescriptor  # ROS only here, so the rest stays ROS-free
    from rclpy.exceptions import ParameterException
    from rclpy.parameter import Parameter

    array_types = {
        str: Parameter.Type.STRING_ARRAY,
        int: Parameter.Type.INTEGER_ARRAY,
        float: Parameter.Type.DOUBLE_ARRAY,
    }
    defaults = to_flat(cls())
    flat = {}
    for p in params_of(cls):
        descriptor = ParameterDescriptor(name=p.name, description=p.help, read_only=True)
        # rclpy checks an override's type against the default's: a mismatch is a bad setting,
        # refused with its reason like any other (not rclpy's traceback)
        try:
            if defaults[p.name] == []:
                # rclpy takes an empty list for a byte array (and then refuses a list of strings),
                # and `[]` in a parameter file arrives unset: declare the type; unset is empty.
                kind = array_types[typing.get_args(p.kind)[0]]
                value = node.declare_parameter(p.name, kind, descriptor).value
                flat[p.name] = [] if value is None else value
            else:
                flat[p.name] = node.declare_parameter(p.name, defaults[p.name], descriptor).value
        except ParameterException as err:
            raise ConfigError(str(err)) from None
    # rclpy hands arrays back as array.array; the dataclass wants lists.
    flat = {k: list(v) if hasattr(v, "tolist") or isinstance(v, tuple) else v for k, v in flat.items()}
    return from_flat(cls, flat)
