"""launch/dpa.launch.py, checked without `ros2 launch` (launch_ros is not on PyPI).

It starts what the run plan says, as `dpa up` does: every node of the plan must be a console
script the workspace installs, the launch file must build its nodes from that plan, and its
default experiment file must be installed where FindPackageShare looks.
"""

import ast
import os
from pathlib import Path

from ament_index_python.packages import get_package_prefix, get_package_share_directory

from dpa_bringup.run_plan import RunFolders, up_plan
from dpa_msgs_py import contract


def share() -> Path:
    return Path(get_package_share_directory("dpa_bringup"))


def test_every_node_of_the_default_plan_is_an_installed_executable(tmp_path):
    plan = up_plan(share() / "config" / "experiments" / "default.yaml", RunFolders(tmp_path))
    nodes = plan.start_order()
    assert nodes[0] == contract.RECORDER_NODE and nodes[-1] == contract.SIM_NODE
    # the default's two tasks share their dynamics: no detector (the paper's experiment has one)
    assert set(nodes) == {
        contract.SIM_NODE,
        contract.LEARNER_NODE,
        contract.EVALUATOR_NODE,
        contract.RECORDER_NODE,
    }
    paper = up_plan(share() / "config" / "experiments" / "paper_halfcheetah.yaml", RunFolders(tmp_path))
    assert contract.DETECTOR_NODE in paper.start_order()
    for n in {*nodes, *paper.start_order()}:
        exe = Path(get_package_prefix(n.package)) / "lib" / n.package / n.executable
        assert exe.exists() and os.access(exe, os.X_OK), f"{exe} (what `ros2 run` would start) is missing"


def test_the_launch_file_starts_the_run_plans_nodes_with_its_parameter_file():
    tree = ast.parse((share() / "launch" / "dpa.launch.py").read_text())
    called = {
        getattr(c.func, "id", getattr(c.func, "attr", "")) for c in ast.walk(tree) if isinstance(c, ast.Call)
    }
    assert {"up_plan", "start_order", "write_params", "Node"} <= called
    node_calls = [
        c for c in ast.walk(tree) if isinstance(c, ast.Call) and getattr(c.func, "id", "") == "Node"
    ]
    assert len(node_calls) == 1  # one per node of the plan, none written by hand


def test_the_default_experiment_is_installed_where_the_launch_file_looks():
    text = (share() / "launch" / "dpa.launch.py").read_text()
    assert '"config", "experiments", "default.yaml"' in text
    assert (share() / "config" / "experiments" / "default.yaml").is_file()
