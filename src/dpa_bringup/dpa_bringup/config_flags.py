"""Command-line flags made from a typed config: each field's name, type, default and help.

`dpa train`, `dpa sweep` and `dpa detect-eval` take their options this way, so a field added
to a config is a flag at once, and the help a user reads is the one `ros2 param describe`
shows. A flag made with `keep=True` defaults to None: the experiment file's value stays
unless the flag is given (`given` collects what was).
"""

from __future__ import annotations

import argparse
import types
import typing
from collections.abc import Iterable
from typing import Any

from dpa_msgs_py.params import params_of, to_flat


def flag_name(field: str) -> str:
    return "--" + field.replace("_", "-").replace(".", "-")


def _value_type(kind: Any) -> Any:
    """`X` of `X | None`, else `kind`."""
    if isinstance(kind, types.UnionType) or typing.get_origin(kind) is typing.Union:
        (kind,) = [k for k in typing.get_args(kind) if k is not type(None)]
    return kind


def _items(item_type: type):
    """A list item read from the command line: 'a,b' is two items, as 'a b' is."""

    def read(text: str) -> list:
        return [item_type(part) for part in text.split(",") if part]

    read.__name__ = item_type.__name__  # argparse names it in its errors
    return read


def add_config_flags(
    parser: argparse.ArgumentParser, cls: type, names: Iterable[str], keep: bool = False
) -> None:
    """A flag for each field of `cls` in `names` (dotted for nested ones): `--num-envs N`,
    `--seeds 1 2 3` (or `1,2,3`), `--learning` / `--no-learning`. With `keep`, the default is
    None (the file's value); otherwise the field's default, shown in the help."""
    params = {p.name: p for p in params_of(cls)}
    defaults = to_flat(cls())
    for name in names:
        p = params[name]  # a KeyError here is a typo in the command's own list
        default = None if keep else defaults[name]
        shown = "" if keep else f" (default: {default})"
        options: dict[str, Any] = {
            "dest": name,
            "default": default,
            "help": (p.help + shown).replace("%", "%%"),
        }
        kind = _value_type(p.kind)
        if kind is bool:
            options["action"] = argparse.BooleanOptionalAction
        elif typing.get_origin(kind) is list:
            (item,) = typing.get_args(kind)
            options.update(type=_items(item), nargs="*", action=_Extend, metavar=name.split(".")[-1].upper())
        else:
            options.update(type=kind, metavar=name.split(".")[-1].upper())
        parser.add_argument(flag_name(name), **options)


class _Extend(argparse.Action):
    """Each token of a list flag may hold several items ('1,2' '3'): one flat list."""

    def __call__(self, parser, namespace, values, option_string=None) -> None:
        setattr(namespace, self.dest, [item for token in values for item in token])


def given(args: argparse.Namespace, names: Iterable[str]) -> dict[str, Any]:
    """The fields among `names` that the command line set (dotted name -> value)."""
    return {name: getattr(args, name) for name in names if getattr(args, name, None) is not None}
