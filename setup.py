"""tmaze: one ROS 2 (ament_python) package, also installable with pip into a plain venv."""

import os
from glob import glob

from setuptools import find_packages, setup

PACKAGE = "tmaze"

setup(
    name=PACKAGE,
    version="0.1.0",
    description="Evolving recurrent-network e-puck controllers in a triple T-maze (MuJoCo + ROS 2)",
    packages=find_packages(include=["tmaze_*"]),
    package_data={"tmaze_contract": ["fastdds_loopback.xml"]},
    python_requires=">=3.11,<3.13",
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        # the parameter files, layout and bundled genome; the bundled runs (config/agents/)
        # are read from the source tree
        (f"share/{PACKAGE}/config", [f for f in glob("config/*") if os.path.isfile(f)]),
        (f"share/{PACKAGE}/launch", glob("launch/*.py")),
    ],
    install_requires=[
        "ros-jazzy-rclpy[fastrtps]>=7.1,<8",
        "ros-jazzy-common-interfaces>=5.3,<6",
        # exactly the MuJoCo the bundled agents were evolved with: 4.1.0 integrates the same
        # model differently (paper run 0's best genome 4.36 -> 3.51; docs/design.md §2.2)
        "mujoco==4.0.1",
        "numpy>=2.0,<3",
        "numba>=0.61,<1",
        "mcap>=1.6,<2",
        "mcap-ros2-support>=0.5,<1",
        "rosbags>=0.10,<1",
        "scipy>=1.11,<2",
        "matplotlib>=3.8,<4",
        "tqdm>=4.66,<5",
        "pyyaml>=6",
    ],
    extras_require={
        # Ray back-end (tmaze evolve --backend ray); in the test extra so CI exercises it.
        "ray": ["ray>=2.61,<3"],
        # Library search strategies (tmaze evolve --strategy; docs/design.md §7.1): pycma's
        # separable CMA-ES, and evosax's SNES and OpenAI-ES, which bring JAX (about 0.9 GB).
        "cma": ["cma>=4.6,<5"],
        "es": ["evosax>=0.3.2,<0.4"],
        "test": [
            "pytest>=8",
            "ruff>=0.6",
            "mypy>=1.14",  # follow_untyped_imports ([tool.mypy])
            "colcon-common-extensions>=0.3",
            "ray>=2.61,<3",
            "cma>=4.6,<5",  # the strategy contract covers every registered strategy
            "evosax>=0.3.2,<0.4",
        ],
    },
    zip_safe=True,
    maintainer="tmaze maintainers",
    maintainer_email="maintainers@tmaze-robotics.org",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "tmaze = tmaze_cli.main:main",
            "sim_node = tmaze_ros.nodes.start:sim_node",
            "controller_node = tmaze_ros.nodes.start:controller_node",
            "evolver_node = tmaze_ros.nodes.start:evolver_node",
            "recorder_node = tmaze_ros.nodes.start:recorder_node",
            "description_node = tmaze_ros.nodes.start:description_node",
        ],
    },
)
