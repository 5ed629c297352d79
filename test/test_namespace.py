"""One robot of many: under `__ns:=/robot1` the simulator, the controller and the
recorder all follow, and the bag reads back under that namespace."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from timeouts import scaled  # noqa: E402

from tmaze_analysis.bag import read_bag  # noqa: E402
from tmaze_controller.genome import load_genome  # noqa: E402
from tmaze_ros.nodes.controller_node import ControllerNode  # noqa: E402
from tmaze_ros.nodes.recorder_node import Recorder  # noqa: E402
from tmaze_ros.nodes.sim_node import SimNode  # noqa: E402

GENOME = load_genome(Path(__file__).resolve().parents[1] / "config/example_genome.json")
STEPS = 40


@pytest.fixture
def robot1():
    context = Context()
    rclpy.init(args=["test", "--ros-args", "-r", "__ns:=/robot1"], context=context)
    try:
        yield context
    finally:
        context.try_shutdown()


@pytest.mark.slow
def test_a_namespaced_graph_records_and_reads_under_its_namespace(robot1, tmp_path):
    sim = SimNode(
        context=robot1,
        parameter_overrides=[
            Parameter("max_steps", value=STEPS),
            Parameter("autostart", value=False),
        ],
    )
    ctl = ControllerNode(
        context=robot1, parameter_overrides=[Parameter("genome", value=GENOME.tolist())]
    )
    recorder = Recorder(robot1, tmp_path / "bag")
    ex = SingleThreadedExecutor(context=robot1)
    for n in (sim.node, ctl.node, recorder.node):
        ex.add_node(n)
    try:
        deadline = time.monotonic() + scaled(20)
        while sim.node.count_subscribers("/robot1/ps0") < 2 and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.02)
        sim.start_episode(5)
        while (sim.running or recorder.message_counts["/robot1/rnn/activity"] <= STEPS) and (
            time.monotonic() < deadline
        ):
            ex.spin_once(timeout_sec=0.02)
    finally:
        recorder.close()
        ex.shutdown()
        ctl.destroy()
        sim.destroy()
    with Reader(tmp_path / "bag") as reader:
        topics = {c.topic for c in reader.connections}
    assert {
        "/robot1/odom",
        "/robot1/task/events",
        "/robot1/maze/markers",
        "/clock",
        "/tf",
    } <= topics
    assert "/odom" not in topics
    (trial,) = read_bag(tmp_path / "bag", namespace="/robot1")
    assert trial.complete and trial.n_steps == STEPS and trial.seed == 5
