"""The ROS-free cores import no ROS: each is imported in a fresh interpreter and sys.modules checked."""

import json
import subprocess
import sys

import pytest

CORES = [
    "dpa_msgs_py.contract",
    "dpa_msgs_py.event_codec",
    "dpa_msgs_py.task_schedule",
    "dpa_runtime.atomic_file",
    "dpa_runtime.float_kernels",
    "dpa_runtime.run_status",
    "dpa_sim.robot_batch",
    "dpa_sim.sim_session",
    "dpa_learner.continual_learner",
    "dpa_detector.dynamics_detector",
    "dpa_detector.detection_session",
    "dpa_recorder.bag_writer",
    "dpa_analysis",
]
ROS_PACKAGES = ("rclpy", "rosidl_runtime_py", "rosidl_parser", "rpyutils")
MESSAGE_PACKAGE_SUFFIXES = ("_msgs", "_srvs", "_interfaces")

CHECK = """
import json, sys
import {module}
print(json.dumps(sorted({{name.split(".")[0] for name in sys.modules}})))
"""


@pytest.mark.parametrize("module", CORES)
def test_importing_a_core_imports_neither_rclpy_nor_a_message_package(module):
    out = subprocess.run(
        [sys.executable, "-c", CHECK.format(module=module)], capture_output=True, text=True, timeout=120
    )
    assert out.returncode == 0, out.stderr
    loaded = json.loads(out.stdout.strip().splitlines()[-1])
    ros = [m for m in loaded if m in ROS_PACKAGES or m.endswith(MESSAGE_PACKAGE_SUFFIXES)]
    assert ros == [], f"importing {module} imported {ros}"


def test_the_check_sees_ros_when_it_is_imported():
    out = subprocess.run(
        [sys.executable, "-c", CHECK.format(module="dpa_msgs_py.batch_codec")],
        capture_output=True,
        text=True,
        timeout=120,
    )
    loaded = json.loads(out.stdout.strip().splitlines()[-1])
    assert "std_msgs" in loaded  # the codec to messages does import them: the check can fail
