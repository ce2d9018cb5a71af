"""The whole DPA system on a ROS 2 installation: `ros2 launch dpa_bringup dpa.launch.py`.

    ros2 launch dpa_bringup dpa.launch.py config:=config/experiments/default.yaml out:=runs/launch1

The same experiment file as `dpa up --config` (its dpa_up section is not a node and is
ignored here). The learner and the evaluator write OUT/learner, the recorder OUT/bag; when the
learner has done its env-steps, everything shuts down. Analyse with `dpa analyse OUT/bag`.
The evaluator's bodies come from its own section of the file (`dpa up` copies the sim's).
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, RegisterEventHandler
from launch.event_handlers import OnProcessExit
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node
from launch_ros.substitutions import FindPackageShare


def generate_launch_description() -> LaunchDescription:
    config = LaunchConfiguration("config")
    out = LaunchConfiguration("out")
    default_config = PathJoinSubstitution(
        [FindPackageShare("dpa_bringup"), "config", "experiments", "default.yaml"]
    )
    learner = Node(
        package="dpa_learner",
        executable="learner_node",
        output="screen",
        # the evaluator below scores every policy, from the first
        parameters=[config, {"out_dir": PathJoinSubstitution([out, "learner"]), "wait_for_evaluator": True}],
    )
    return LaunchDescription(
        [
            DeclareLaunchArgument(
                "config", default_value=default_config, description="experiment parameter file"
            ),
            DeclareLaunchArgument("out", default_value="runs/launch", description="output folder of the run"),
            Node(
                package="dpa_recorder",
                executable="recorder_node",
                output="screen",
                parameters=[config, {"out_dir": PathJoinSubstitution([out, "bag"])}],
            ),
            Node(package="dpa_detector", executable="detector_node", output="screen", parameters=[config]),
            Node(
                package="dpa_evaluator",
                executable="evaluator_node",
                output="screen",
                parameters=[config, {"out_dir": PathJoinSubstitution([out, "learner"])}],
            ),
            learner,
            Node(package="dpa_sim", executable="sim_node", output="screen", parameters=[config]),
            # The run is over when the learner has done its env-steps.
            RegisterEventHandler(
                OnProcessExit(
                    target_action=learner, on_exit=[EmitEvent(event=Shutdown(reason="learner done"))]
                )
            ),
        ]
    )
