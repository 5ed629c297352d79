"""Bring up the tmaze graph on a ROS 2 Jazzy install (after `colcon build`):

    ros2 launch tmaze tmaze.launch.py genome_file:=best_genome.npy [lockstep:=false
        real_time_factor:=1.0] [record:=/tmp/bag] [trial_seed:=0]

The simulator and the controller (and, with `record`, the recorder) run as separate nodes,
the same as `tmaze up --processes`.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node


def generate_launch_description() -> LaunchDescription:
    args = {
        "genome_file": ("", "genome .npy or .json for the controller"),
        "lockstep": ("true", "the simulator waits for each command"),
        "real_time_factor": ("1.0", "free-running speed (lockstep:=false)"),
        "trial_seed": ("0", "trial seed of the first episode"),
        "max_steps": ("5000", "episode timeout in control steps"),
        "record": ("", "bag directory to record into (empty: no recording)"),
    }
    cfg = {name: LaunchConfiguration(name) for name in args}
    return LaunchDescription(
        [
            *(
                DeclareLaunchArgument(n, default_value=d, description=h)
                for n, (d, h) in args.items()
            ),
            Node(
                package="tmaze",
                executable="sim_node",
                name="tmaze_sim",
                parameters=[
                    {
                        "lockstep": cfg["lockstep"],
                        "real_time_factor": cfg["real_time_factor"],
                        "trial_seed": cfg["trial_seed"],
                        "max_steps": cfg["max_steps"],
                    }
                ],
            ),
            Node(
                package="tmaze",
                executable="controller_node",
                name="tmaze_controller",
                parameters=[{"genome_file": cfg["genome_file"], "lockstep": cfg["lockstep"]}],
            ),
            Node(
                package="tmaze",
                executable="recorder_node",
                name="tmaze_recorder",
                parameters=[{"output": cfg["record"]}],
                condition=IfCondition(PythonExpression(["'", cfg["record"], "' != ''"])),
            ),
        ]
    )
