"""launch/dpa.launch.py, checked without `ros2 launch` (launch_ros is not on PyPI).

Its Node actions must name console scripts the workspace installs, and its default
experiment file must be installed where FindPackageShare looks.
"""

import ast
import os
from pathlib import Path

from ament_index_python.packages import get_package_prefix, get_package_share_directory


def node_actions(path: Path) -> list[dict[str, str]]:
    tree = ast.parse(path.read_text())
    found = []
    for call in ast.walk(tree):
        if isinstance(call, ast.Call) and getattr(call.func, "id", "") == "Node":
            found.append(
                {kw.arg: kw.value.value for kw in call.keywords if isinstance(kw.value, ast.Constant)}
            )
    return found


def test_every_node_of_the_launch_file_is_an_installed_executable():
    share = Path(get_package_share_directory("dpa_bringup"))
    nodes = node_actions(share / "launch" / "dpa.launch.py")
    assert {n["package"] for n in nodes} == {
        "dpa_sim",
        "dpa_learner",
        "dpa_detector",
        "dpa_evaluator",
        "dpa_recorder",
    }
    for n in nodes:
        exe = Path(get_package_prefix(n["package"])) / "lib" / n["package"] / n["executable"]
        assert exe.exists() and os.access(exe, os.X_OK), f"{exe} (what `ros2 run` would start) is missing"


def test_the_default_experiment_is_installed_where_the_launch_file_looks():
    share = Path(get_package_share_directory("dpa_bringup"))
    text = (share / "launch" / "dpa.launch.py").read_text()
    assert '"config", "experiments", "default.yaml"' in text
    assert (share / "config" / "experiments" / "default.yaml").is_file()
