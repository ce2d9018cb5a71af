from dataclasses import dataclass

import pytest
import rclpy
from rclpy.context import Context
from rclpy.node import Node
from rclpy.parameter import Parameter

from dpa_msgs_py.params import (
    ConfigError,
    declare_parameters,
    from_assignments,
    from_flat,
    load_params,
    option,
    params_of,
    to_flat,
)


@dataclass
class Inner:
    gain: float = option(0.5, "a gain")
    enabled: bool = option(False, "a switch")


@dataclass
class Outer:
    count: int = option(3, "a count")
    names: list[str] = option(["a", "b"], "some names")
    label: str = option("x", "a label")
    inner: Inner = option(Inner(), "nested")


def write(tmp_path, text):
    path = tmp_path / "params.yaml"
    path.write_text(text)
    return path


def test_nested_fields_become_dotted_params_with_help():
    params = {p.name: p for p in params_of(Outer)}
    assert set(params) == {"count", "names", "label", "inner.gain", "inner.enabled"}
    assert params["inner.gain"].help == "a gain"
    assert to_flat(Outer())["inner.enabled"] is False


def test_yaml_overrides_defaults_and_coerces_ints_to_floats(tmp_path):
    path = write(tmp_path, "node:\n  ros__parameters:\n    count: 7\n    inner:\n      gain: 2\n")
    cfg = load_params(Outer, path, "node")
    assert cfg.count == 7 and cfg.inner.gain == 2.0 and isinstance(cfg.inner.gain, float)
    assert cfg.names == ["a", "b"] and cfg.inner.enabled is False


def test_wildcard_section_applies(tmp_path):
    path = write(
        tmp_path, "/**:\n  ros__parameters:\n    label: y\nnode:\n  ros__parameters:\n    count: 1\n"
    )
    cfg = load_params(Outer, path, "node")
    assert (cfg.label, cfg.count) == ("y", 1)


@pytest.mark.parametrize(
    "text,match",
    [
        ("node:\n  ros__parameters:\n    cuont: 7\n", "unknown parameters.*cuont"),
        ("node:\n  ros__parameters:\n    count: 7.5\n", "'count' must be int"),
        ("node:\n  ros__parameters:\n    inner: {enabled: 1}\n", "'inner.enabled' must be bool"),
        ("node:\n  ros__parameters:\n    names: [a, 3]\n", r"'names\[1\]' must be str"),
        ("node:\n  count: 7\n", "needs a 'ros__parameters' mapping"),
        ("node: [\n", "cannot read parameter file"),
    ],
)
def test_bad_files_give_clear_errors(tmp_path, text, match):
    with pytest.raises(ConfigError, match=match):
        load_params(Outer, write(tmp_path, text), "node")


def test_command_line_assignments_read_values_as_yaml_over_a_base():
    base = Outer(count=9)
    cfg = from_assignments(Outer, ["inner.enabled=false", "inner.gain=-.inf", "names=[c]"], base=base)
    assert cfg.inner.enabled is False and cfg.inner.gain == float("-inf") and cfg.names == ["c"]
    assert cfg.count == 9 and base.names == ["a", "b"]  # the base's other values, the base untouched
    assert from_assignments(Outer, ["label=a=b"]).label == "a=b"  # only the first '=' splits


@pytest.mark.parametrize(
    "item,match",
    [
        ("count", "expected NAME=VALUE"),
        ("=3", "expected NAME=VALUE"),
        ("cuont=3", "unknown parameters.*cuont"),
        ("inner.enabled=yes please", "'inner.enabled' must be bool"),
        ("names=[a", "not YAML"),
    ],
)
def test_bad_command_line_assignments_give_clear_errors(item, match):
    with pytest.raises(ConfigError, match=match):
        from_assignments(Outer, [item])


def test_defaults_are_not_shared_between_instances():
    a, b = Outer(), Outer()
    a.names.append("z")
    a.inner.gain = 9.0
    assert b.names == ["a", "b"] and b.inner.gain == 0.5


def test_declare_parameters_on_a_real_node_reads_overrides():
    context = Context()
    rclpy.init(context=context)
    try:
        node = Node(
            "params_test",
            context=context,
            parameter_overrides=[Parameter("count", value=11), Parameter("inner.enabled", value=True)],
        )
        cfg = declare_parameters(node, Outer)
        assert cfg == from_flat(Outer, {"count": 11, "inner.enabled": True})
        descriptor = node.describe_parameter("inner.gain")
        assert descriptor.description == "a gain" and descriptor.read_only
        node.destroy_node()
    finally:
        rclpy.try_shutdown(context=context)


def test_nest_writes_what_read_params_file_reads_back(tmp_path):
    import yaml

    from dpa_msgs_py.params import nest, read_params_file

    flat = to_flat(Outer())
    path = tmp_path / "p.yaml"
    path.write_text(yaml.safe_dump({"node": {"ros__parameters": nest(flat)}}))
    assert read_params_file(path, "node") == flat
