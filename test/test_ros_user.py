"""The ROS user's path: a rosdep-clean package.xml, the launch file, the real-robot
configuration, frames, parameters and namespaces."""

from __future__ import annotations

import argparse
import ast
import importlib.util
import re
import sys
import types
from pathlib import Path

import pytest
import yaml
from catkin_pkg.package import parse_package

REPO = Path(__file__).resolve().parents[1]
SOURCES = [*REPO.glob("tmaze_*/*.py"), *REPO.glob("launch/*.py")]
# Python modules under their rosdep keys (ROS packages are imported under their own names).
PYTHON_KEYS = {
    "numpy": "python3-numpy",
    "scipy": "python3-scipy",
    "matplotlib": "python3-matplotlib",
    "yaml": "python3-yaml",
    "tqdm": "python3-tqdm",
}
ROS_PACKAGES = {
    "rclpy",
    "ament_index_python",
    "launch",
    "launch_ros",
    "std_msgs",
    "std_srvs",
    "sensor_msgs",
    "geometry_msgs",
    "nav_msgs",
    "rosgraph_msgs",
    "rcl_interfaces",
    "builtin_interfaces",
    "tf2_msgs",
    "visualization_msgs",
}
# No rosdep key: docs/ros.md's pip line, import name -> distribution.
PIP_ONLY = {"mujoco": "mujoco", "numba": "numba", "mcap": "mcap", "rosbags": "rosbags"}
# extras (--backend ray, --strategy), imported only where they run
OPTIONAL = {"ray", "cma", "evosax", "jax", "optax"}


def imported_modules() -> set[str]:
    """Top-level names of every absolute import in the package's sources."""
    names = set()
    for path in SOURCES:
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                names |= {a.name.split(".")[0] for a in node.names}
            elif isinstance(node, ast.ImportFrom) and node.level == 0:
                names.add(node.module.split(".")[0])
    own = {p.parent.name for p in SOURCES}
    return names - set(sys.stdlib_module_names) - own - {"__future__"}


def install_requires() -> dict[str, str]:
    """setup.py's install_requires, distribution name -> requirement string."""
    for node in ast.walk(ast.parse((REPO / "setup.py").read_text())):
        if isinstance(node, ast.keyword) and node.arg == "install_requires":
            reqs = ast.literal_eval(node.value)
            return {re.split(r"[\[<>=]", r)[0]: r for r in reqs}
    raise AssertionError("setup.py has no install_requires")


def test_package_xml_declares_every_import_under_its_rosdep_key():
    package = parse_package(REPO / "package.xml")
    declared = {d.name for d in package.exec_depends}
    imports = imported_modules()
    unknown = imports - set(PYTHON_KEYS) - ROS_PACKAGES - set(PIP_ONLY) - OPTIONAL
    assert not unknown, f"imports with no rosdep key or pip entry in this test: {unknown}"
    missing = {PYTHON_KEYS.get(m, m) for m in imports & (set(PYTHON_KEYS) | ROS_PACKAGES)}
    assert missing <= declared, f"package.xml lacks {missing - declared}"


# The rosdep keys of the pip-only dependencies (rosdistro's rosdep/python.yaml), none of which
# installs the version setup.py asks for; mcap has none.
PIP_ONLY_ROSDEP_KEYS = {
    "mujoco": "python3-mujoco-pip",
    "numba": "python3-numba",
    "rosbags": "python3-rosbags-pip",
    "mcap-ros2-support": "mcap-ros2-support",
}


def test_package_xml_names_the_rosdep_keys_it_does_not_use():
    text = " ".join((REPO / "package.xml").read_text().split())
    comment = text[text.index("<!--") : text.index("-->")]
    for distribution, key in PIP_ONLY_ROSDEP_KEYS.items():
        assert f" {key} " in comment, distribution
    assert "have none" not in comment and "mcap itself has no key" in comment


def test_the_ros_page_pip_line_installs_every_pip_only_dependency_as_setup_py_pins_it():
    lines = [
        line
        for line in (REPO / "docs" / "ros.md").read_text().splitlines()
        if line.startswith("python3 -m pip install")
    ]
    assert len(lines) == 1, lines
    pins = install_requires()
    for distribution in (*PIP_ONLY.values(), "mcap-ros2-support"):
        assert f"'{pins[distribution]}'" in lines[0], distribution


# --- the launch file, loaded with stand-ins for launch and launch_ros (not on PyPI) -----------


class Recorded:
    """A stand-in launch class: keeps its arguments."""

    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


class StubShutdown(Recorded):
    pass


class StubConfiguration(Recorded):
    def perform(self, context):
        return context[self.args[0]]


@pytest.fixture
def launch_file(monkeypatch):
    """The launch file's module, its launch imports answered by recording stand-ins."""
    stubs = {
        "launch": {"LaunchDescription": Recorded},
        "launch.actions": {
            "DeclareLaunchArgument": Recorded,
            "OpaqueFunction": Recorded,
            "RegisterEventHandler": Recorded,
            "Shutdown": StubShutdown,
        },
        "launch.event_handlers": {"OnProcessExit": Recorded},
        "launch.substitutions": {"LaunchConfiguration": StubConfiguration},
        "launch_ros": {},
        "launch_ros.actions": {"Node": Recorded},
    }
    for name, attributes in stubs.items():
        module = types.ModuleType(name)
        module.__dict__.update(attributes)
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location("tmaze_launch", REPO / "launch/tmaze.launch.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    monkeypatch.setattr(module, "share_directory", lambda: REPO)  # the source tree's layout
    monkeypatch.setattr(module, "has_package", lambda name: False)  # a pip-installed ROS
    return module


def launched(module, **arguments):
    """The launch file's arguments (name -> default) and its nodes (executable -> kwargs) for
    these arguments (the rest at their defaults)."""
    description = module.generate_launch_description()
    declared, opaque = description.args[0][:-1], description.args[0][-1]
    defaults = {a.args[0]: a.kwargs["default_value"] for a in declared}
    context = {**defaults, **arguments}
    actions = opaque.kwargs["function"](context)
    nodes = {n.kwargs["executable"]: n.kwargs for n in actions if "executable" in n.kwargs}
    return defaults, nodes


def exit_handlers(module, **arguments):
    """executable -> the actions the launch takes when that node's process exits."""
    description = module.generate_launch_description()
    context = {a.args[0]: a.kwargs["default_value"] for a in description.args[0][:-1]}
    actions = description.args[0][-1].kwargs["function"]({**context, **arguments})
    out = {}
    for action in actions:
        if "executable" in action.kwargs:
            continue
        (handler,) = action.args
        node = handler.kwargs["target_action"]
        event = types.SimpleNamespace(action=types.SimpleNamespace(name="tmaze_sim"), returncode=2)
        out[node.kwargs["executable"]] = handler.kwargs["on_exit"](event, None)
    return out


def merged(parameters):
    """The dictionaries of a Node's parameters list, merged in order (files left out)."""
    out = {}
    for p in parameters:
        if isinstance(p, dict):
            out |= p
    return out


def test_the_launch_defaults_drive_the_sim_with_the_bundled_genome(launch_file):
    defaults, nodes = launched(launch_file)
    assert {"namespace", "use_sim_time", "params_file", "record", "robot"} <= set(defaults)
    assert set(nodes) == {"sim_node", "controller_node", "description_node"}
    controller = merged(nodes["controller_node"]["parameters"])
    assert Path(controller["genome_file"]) == REPO / "config/example_genome.json"
    assert Path(controller["genome_file"]).is_file()
    assert controller["use_sim_time"] is True
    assert "use_sim_time" not in merged(nodes["sim_node"]["parameters"])


def test_launch_arguments_arrive_typed_and_namespaced(launch_file):
    _, nodes = launched(
        launch_file,
        real_time_factor="2",
        lockstep="false",
        trial_seed="3",
        namespace="/robot1",
        record="/tmp/bag",
        params_file="/tmp/p.yaml",
        use_sim_time="false",
    )
    sim = merged(nodes["sim_node"]["parameters"])
    assert sim == {
        "real_time_factor": 2.0,
        "lockstep": False,
        "trial_seed": 3,
        "robot_description": False,  # the launch's robot model publishes it
    }
    assert type(sim["real_time_factor"]) is float and type(sim["trial_seed"]) is int
    assert merged(nodes["controller_node"]["parameters"])["lockstep"] is False
    assert merged(nodes["recorder_node"]["parameters"]) == {
        "output": "/tmp/bag",
        "use_sim_time": False,
    }
    for node in nodes.values():
        assert node["namespace"] == "/robot1" and node["parameters"][0] == "/tmp/p.yaml"
        # each robot its own clock: the simulator's /clock and the sim-time nodes' follow
        assert ("/clock", "clock") in node["remappings"]
    for node in launched(launch_file)[1].values():
        assert ("/clock", "clock") not in node.get("remappings", [])
    with pytest.raises(ValueError, match="true or false"):
        launched(launch_file, lockstep="maybe")


def test_the_task_arguments_reach_the_simulator_and_the_controller(launch_file):
    _, nodes = launched(launch_file, task="memory", task_set="repeat_penalty=1.0,door_set=paper")
    for name in ("sim_node", "controller_node"):
        parameters = merged(nodes[name]["parameters"])
        assert parameters["task"] == "memory"
        assert parameters["task_set"] == ["repeat_penalty=1.0", "door_set=paper"]
    for node in launched(launch_file)[1].values():  # left empty: the nodes' default, paper
        assert not {"task", "task_set"} & set(merged(node.get("parameters", [])))


def test_robot_real_runs_the_controller_from_the_shipped_config(launch_file):
    _, nodes = launched(launch_file, robot="real", record="/tmp/bag")
    assert set(nodes) == {"controller_node", "recorder_node", "description_node"}
    controller = nodes["controller_node"]
    assert Path(controller["parameters"][0]) == REPO / "config/epuck_real.yaml"
    assert controller["remappings"] == [("camera/image_raw", "image_raw")]
    # the recorder records the driver's images under the name the controller reads them by
    assert nodes["recorder_node"]["remappings"] == controller["remappings"]
    assert merged(controller["parameters"])["use_sim_time"] is False
    recorder = merged(nodes["recorder_node"]["parameters"])
    # without tf2_msgs the bag's /tf_static is the real robot's frames, as its driver has them
    assert recorder["use_sim_time"] is False and recorder["sensor_frames"] == "epuck_ros2"
    shipped = yaml.safe_load((REPO / "config/epuck_real.yaml").read_text())
    parameters = shipped["/**/tmaze_controller"]["ros__parameters"]
    assert parameters["lockstep"] is False and parameters["command_interface"] == "cmd_vel"


def test_every_tmaze_command_says_what_it_does_in_one_line():
    from tmaze_cli.main import COMMANDS, build_parser

    parser = build_parser()
    (sub,) = [a for a in parser._actions if isinstance(a, argparse._SubParsersAction)]
    helps = {choice.dest: choice.help for choice in sub._choices_actions}
    assert set(helps) == set(COMMANDS)
    for name, text in helps.items():
        assert text and "\n" not in text and len(text) <= 80, name


@pytest.mark.parametrize("robot", ["sim", "real"])
def test_the_launch_shuts_down_when_any_of_its_nodes_exits(launch_file, robot):
    """A simulator that exits on a bad argument (max_steps:=-3) must not leave the controller
    driving on: every node's exit shuts the launch down."""
    _, nodes = launched(launch_file, robot=robot, record="/tmp/bag")
    handlers = exit_handlers(launch_file, robot=robot, record="/tmp/bag")
    assert set(handlers) == set(nodes)
    for executable, actions in handlers.items():
        (shutdown,) = actions
        assert isinstance(shutdown, StubShutdown), executable
        assert shutdown.kwargs["reason"].startswith("tmaze_sim exited (status 2)"), executable


@pytest.mark.parametrize("installed", [True, False])
@pytest.mark.parametrize(
    ("robot", "namespace", "frames", "prefix"),
    [
        ("sim", "", "sim", ""),
        ("sim", "/robot1", "sim", "robot1/"),
        ("real", "/epuck", "epuck_ros2", ""),
    ],
)
def test_the_launch_publishes_the_robot_model(
    launch_file, monkeypatch, installed, robot, namespace, frames, prefix
):
    """The launch, not sim_node, publishes robot_description, for the real robot too:
    robot_state_publisher with the e-puck's URDF where it is installed, else description_node;
    the simulator's own is turned off, so each frame has one publisher."""
    from tmaze_contract.urdf import epuck_urdf

    monkeypatch.setattr(launch_file, "has_package", lambda name: installed)
    _, nodes = launched(launch_file, robot=robot, namespace=namespace)
    if robot == "sim":
        assert merged(nodes["sim_node"]["parameters"])["robot_description"] is False
    if installed:
        model = nodes.pop("robot_state_publisher")
        assert model["package"] == "robot_state_publisher"
        assert merged(model["parameters"]) == {"robot_description": epuck_urdf(prefix, frames)}
    else:
        model = nodes.pop("description_node")
        assert model["package"] == "tmaze"
        assert merged(model["parameters"]) == {"robot": frames, "frame_prefix": prefix}
    assert model["namespace"] == namespace
    assert "robot_state_publisher" not in nodes and "description_node" not in nodes
