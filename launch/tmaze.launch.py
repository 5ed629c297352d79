"""Bring up the tmaze graph on a ROS 2 Jazzy install (after `colcon build`):

    ros2 launch tmaze tmaze.launch.py                       # the sim and the bundled genome
    ros2 launch tmaze tmaze.launch.py lockstep:=false real_time_factor:=2 record:=/tmp/bag
    ros2 launch tmaze tmaze.launch.py robot:=real namespace:=/epuck genome_file:=best.npy

robot:=sim (default) runs the simulator, the controller and (with `record`) the recorder as
separate nodes, the same as `tmaze up --processes`; robot:=real runs the controller (and the
recorder) against the epuck_ros2 driver, with the parameters of config/epuck_real.yaml and the
driver's camera topic remapped in (`camera/image_raw` -> `image_raw`). The nodes live in
`namespace`, each robot with a clock of its own there (`/clock` remapped to `clock`) and tf
frames prefixed with the namespace (sim_node's `frame_prefix`). Arguments left empty keep the
node's default (or what `params_file` sets, a ROS 2 parameters file applied to every node before
the arguments); the others are converted to the parameter's type here, so `real_time_factor:=2`
is the double 2.0. `use_sim_time` (default true) applies to the controller and the recorder with
the simulator; sim_node publishes /clock and never runs on it, and on the real robot every node
runs on the wall clock.

The robot model: the e-puck's URDF (the simulator's sensor poses, or on robot:=real the
epuck_ros2 driver's frames and its camera's image frame) latched on `robot_description`, with
its fixed joints on /tf_static, by robot_state_publisher where it is installed, else by tmaze's
description_node (the same, without robot_state_publisher; /tf_static needs tf2_msgs); sim_node
then leaves both to it (`robot_description:=false`).

Every node is needed for what was asked (the world, the controller, the bag), so when any one
exits, a bad argument such as `max_steps:=-3` among the reasons, the launch shuts down (the
others get SIGINT: the controller stops the robot, the recorder finishes its bag).
"""

from pathlib import Path

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction, RegisterEventHandler, Shutdown
from launch.event_handlers import OnProcessExit
from launch.substitutions import LaunchConfiguration

PACKAGE = "tmaze"
REAL_ROBOT_PARAMS = "epuck_real.yaml"
ROBOT_STATE_PUBLISHER = "robot_state_publisher"
# The epuck_ros2 camera node publishes `image_raw` (relative: under the driver's namespace).
REAL_ROBOT_REMAPS = [("camera/image_raw", "image_raw")]
# In a namespace each robot has a clock of its own (/robot1/clock): sim_node publishes /clock,
# and the nodes on sim time (rclpy's time source) subscribe to it, so one remap moves both.
NAMESPACED_REMAPS = [("/clock", "clock")]

# name -> (default, description, type of the parameter it sets; None: not a node parameter)
ARGUMENTS = {
    "robot": ("sim", "sim: the MuJoCo simulator; real: an e-puck with epuck_ros2", None),
    "genome_file": ("", "genome .npy or .json (empty: the bundled example genome)", str),
    "lockstep": ("", "the simulator waits for each command (default true)", bool),
    "real_time_factor": ("", "free-running speed, lockstep:=false (default 1.0)", float),
    "trial_seed": ("", "trial seed of the first episode (default 0)", int),
    "max_steps": ("", "episode timeout in control steps (default 5000)", int),
    "task": ("", "the task preset the simulator and controller run (default paper)", str),
    "task_set": ("", "KNOB=VALUE,... overrides of the task's knobs (default none)", list),
    "record": ("", "bag directory to record into (empty: no recording)", str),
    "namespace": ("", "ROS namespace of every node", None),
    "use_sim_time": ("true", "controller and recorder follow /clock (robot:=sim)", bool),
    "params_file": ("", "ROS 2 parameters file for every node, applied first", None),
}
CHOICES = {"robot": ["sim", "real"]}


def typed(value: str, kind: type) -> object:
    """A launch argument's text as the parameter's type ('2' -> 2.0 for a double; a list from
    comma-separated items)."""
    if kind is list:
        return [item for item in value.split(",") if item]
    if kind is bool:
        if value.lower() not in ("true", "false"):
            raise ValueError(f"expected true or false, got {value!r}")
        return value.lower() == "true"
    return kind(value)


def share_directory() -> Path:
    """The installed share/tmaze (config/ and launch/)."""
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory(PACKAGE))


def has_package(name: str) -> bool:
    """Whether the ROS package ``name`` is installed (in the ament index)."""
    from ament_index_python.packages import PackageNotFoundError, get_package_share_directory

    try:
        get_package_share_directory(name)
    except PackageNotFoundError:
        return False
    return True


def robot_model(robot: str, prefix: str, files: list, common: dict) -> object:
    """The node that latches the robot's URDF and its fixed frames: robot_state_publisher where
    it exists, else tmaze's description_node (the same topics); ``files`` and ``common`` (the
    parameter files, namespace, remaps) as every node's."""
    from launch_ros.actions import Node

    from tmaze_contract.urdf import epuck_urdf

    if has_package(ROBOT_STATE_PUBLISHER):
        return Node(
            package=ROBOT_STATE_PUBLISHER,
            executable=ROBOT_STATE_PUBLISHER,
            name=ROBOT_STATE_PUBLISHER,
            # the frames are prefixed in the URDF itself, as sim_node's own would be
            parameters=[*files, {"robot_description": epuck_urdf(prefix, robot)}],
            **common,
        )
    return Node(
        package=PACKAGE,
        executable="description_node",
        name="tmaze_description",
        parameters=[*files, {"robot": robot, "frame_prefix": prefix}],
        **common,
    )


def nodes(context: object) -> list:
    """The nodes for the arguments given (run by launch once the arguments are known)."""
    from launch_ros.actions import Node

    value = {name: LaunchConfiguration(name).perform(context) for name in ARGUMENTS}
    given = {
        name: typed(value[name], kind)
        for name, (_, _, kind) in ARGUMENTS.items()
        if kind is not None and value[name] != ""
    }
    share = share_directory()
    genome = given.get("genome_file") or str(share / "config" / "example_genome.json")
    real = value["robot"] == "real"
    files = [value["params_file"]] if value["params_file"] else []
    use_sim_time = False if real else given["use_sim_time"]
    common = {"namespace": value["namespace"], "output": "screen"}
    namespaced = value["namespace"].strip("/") != ""
    remaps = [*(REAL_ROBOT_REMAPS if real else []), *(NAMESPACED_REMAPS if namespaced else [])]

    def pick(*names: str) -> dict:
        return {n: given[n] for n in names if n in given}

    controller_parameters = [
        *files,
        # the task's reflex, on the real robot too
        {"genome_file": genome, "use_sim_time": use_sim_time, **pick("task", "task_set")},
    ]
    if real:
        controller_parameters.insert(0, str(share / "config" / REAL_ROBOT_PARAMS))
    else:
        controller_parameters[-1].update(pick("lockstep"))
    actions = [
        Node(
            package=PACKAGE,
            executable="controller_node",
            name="tmaze_controller",
            parameters=controller_parameters,
            remappings=remaps,
            **common,
        )
    ]
    if not real:
        # the robot model comes from robot_model() below, so each frame has one publisher
        sim = pick("lockstep", "real_time_factor", "trial_seed", "max_steps", "task", "task_set")
        sim["robot_description"] = False
        actions.insert(
            0,
            Node(
                package=PACKAGE,
                executable="sim_node",
                name="tmaze_sim",
                parameters=[*files, sim],
                remappings=remaps,
                **common,
            ),
        )
    if value["record"]:
        actions.append(
            Node(
                package=PACKAGE,
                executable="recorder_node",
                name="tmaze_recorder",
                parameters=[
                    *files,
                    # without tf2_msgs the bag's /tf_static: the driver's frames on a real robot
                    {"output": value["record"], "use_sim_time": use_sim_time}
                    | ({"sensor_frames": "epuck_ros2"} if real else {}),
                ],
                # the camera's remap too: the bag records the images as the controller sees them
                remappings=remaps,
                **common,
            )
        )
    from tmaze_contract.scene import frame_prefix

    # the driver names its frames without a prefix; a simulator's carry its namespace's
    prefix = "" if real else frame_prefix(value["namespace"])
    model = robot_model(
        "epuck_ros2" if real else "sim", prefix, files, common | {"remappings": remaps}
    )
    actions.append(model)
    return [*actions, *(shutdown_when_it_exits(node) for node in actions)]


def shutdown_when_it_exits(node: object) -> RegisterEventHandler:
    """Shut the launch down when ``node``'s process exits, for whatever reason."""

    def shutdown(event: object, context: object) -> list:
        # a launch.events.process.ProcessExited
        name = getattr(getattr(event, "action", None), "name", "a node")
        code = getattr(event, "returncode", None)
        return [Shutdown(reason=f"{name} exited (status {code}): the graph cannot go on")]

    return RegisterEventHandler(OnProcessExit(target_action=node, on_exit=shutdown))


def generate_launch_description() -> LaunchDescription:
    return LaunchDescription(
        [
            *(
                DeclareLaunchArgument(
                    name, default_value=default, description=text, choices=CHOICES.get(name)
                )
                for name, (default, text, _) in ARGUMENTS.items()
            ),
            OpaqueFunction(function=nodes),
        ]
    )
