"""The whole DPA system on a ROS 2 installation: `ros2 launch dpa_bringup dpa.launch.py`.

    ros2 launch dpa_bringup dpa.launch.py config:=config/experiments/default.yaml out:=runs/launch1

The same experiment file, the same run plan (`dpa_bringup.run_plan`) as `dpa up --config`: the
same nodes, with the same parameters (OUT/params.yaml), started in the same order. The learner
and the evaluator write OUT/learner, the recorder OUT/bag; when the learner has done its
env-steps, everything shuts down. Analyse with `dpa analyse OUT/bag`. What `dpa up` adds
beyond the launch: restarts of a node that dies, `--resume`, the report at the end.
"""

from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare

from dpa_bringup.run_plan import RunFolders, up_plan
from dpa_msgs_py import contract


def _nodes(context):
    """The plan's nodes, each with the run's parameter file; the run ends with the learner."""
    folders = RunFolders(Path(LaunchConfiguration("out").perform(context)))
    plan = up_plan(Path(LaunchConfiguration("config").perform(context)), folders)
    folders.root.mkdir(parents=True, exist_ok=True)
    plan.write_params(folders.params)
    nodes = {
        info: Node(
            package=info.package,
            executable=info.executable,
            output="screen",
            parameters=[str(folders.params)],
        )
        for info in plan.start_order()
    }
    done = OnProcessExit(
        target_action=nodes[contract.LEARNER_NODE], on_exit=[EmitEvent(event=Shutdown(reason="learner done"))]
    )
    return [*nodes.values(), RegisterEventHandler(done)]


def generate_launch_description() -> LaunchDescription:
    default_config = PathJoinSubstitution(
        [FindPackageShare("dpa_bringup"), "config", "experiments", "default.yaml"]
    )
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "config", default_value=default_config, description="experiment parameter file"
            ),
            DeclareLaunchArgument("out", default_value="runs/launch", description="output folder of the run"),
            OpaqueFunction(function=_nodes),
        ]
    )
