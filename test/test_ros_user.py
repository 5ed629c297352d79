"""The ROS user's path (issue 14): a rosdep-clean package.xml, the launch file, the real-robot
configuration, frames, parameters and namespaces."""

from __future__ import annotations

import ast
import re
import sys
from pathlib import Path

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
# No rosdep key: the README's pip line, import name -> distribution.
PIP_ONLY = {"mujoco": "mujoco", "numba": "numba", "mcap": "mcap", "rosbags": "rosbags"}
OPTIONAL = {"ray"}  # an extra (tmaze evolve --backend ray), imported only there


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


def test_the_readme_pip_line_installs_every_pip_only_dependency_as_setup_py_pins_it():
    lines = [
        line
        for line in (REPO / "README.md").read_text().splitlines()
        if line.startswith("python3 -m pip install")
    ]
    assert len(lines) == 1, lines
    pins = install_requires()
    for distribution in (*PIP_ONLY.values(), "mcap-ros2-support"):
        assert f"'{pins[distribution]}'" in lines[0], distribution
