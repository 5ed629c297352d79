"""Two simulated robots side by side, as docs/ros.md starts them: each simulator and recorder a
process of its own under `-r __ns:=/robotN -r /clock:=clock`. Each robot must have a clock of
its own (each bag holds its robot's clock only, and a sim-time controller sees no jump back in
time) and frames of its own on the shared /tf (prefixed with the namespace)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from rclpy.context import Context  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from rosbags.typesys import Stores, get_typestore  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from timeouts import scaled  # noqa: E402

from tmaze_controller.genome import load_genome  # noqa: E402
from tmaze_ros.nodes.controller_node import ControllerNode  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
GENOME = load_genome(REPO / "config/example_genome.json")
ROBOTS = ("/robot1", "/robot2")
TICKS = 60  # clock messages each robot must have published before the recorders stop
DEADLINE_S = 120.0
pytestmark = pytest.mark.slow


def ros_args(namespace: str) -> list[str]:
    """docs/ros.md's arguments for one robot of many."""
    return ["--ros-args", "-r", f"__ns:={namespace}", "-r", "/clock:=clock"]


def node_process(module: str, args: list[str], log) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", f"import sys; from {module} import main; sys.exit(main())", *args],
        env=os.environ,
        stdout=log,
        stderr=subprocess.STDOUT,
    )


@pytest.fixture
def robot1():
    context = Context()
    rclpy.init(args=["test", *ros_args("/robot1")], context=context)
    try:
        yield context
    finally:
        context.try_shutdown()


def test_two_robots_have_a_clock_and_frames_each(robot1, tmp_path):
    log = (tmp_path / "nodes.log").open("w+")
    processes = []
    for ns in ROBOTS:
        processes.append(
            node_process(
                "tmaze_ros.nodes.recorder_node",
                ["--output", str(tmp_path / ns.strip("/")), *ros_args(ns)],
                log,
            )
        )
        processes.append(
            node_process("tmaze_ros.nodes.sim_node", ["--free-running", *ros_args(ns)], log)
        )
    controller = ControllerNode(
        context=robot1,
        parameter_overrides=[
            Parameter("genome", value=GENOME.tolist()),
            Parameter("lockstep", value=False),
            Parameter("use_sim_time", value=True),
        ],
    )
    jumps: list[int] = []
    from rclpy.clock import JumpThreshold
    from rclpy.duration import Duration

    threshold = JumpThreshold(
        min_forward=None, min_backward=Duration(nanoseconds=-1), on_clock_change=True
    )
    handle = controller.node.get_clock().create_jump_callback(
        threshold, post_callback=lambda jump: jumps.append(jump.delta.nanoseconds)
    )
    ticks = {ns: [] for ns in ROBOTS}
    watcher = rclpy.create_node("watcher", namespace="/", context=robot1)
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    for ns in ROBOTS:
        # absolute names: this context's /clock remap must not move them
        watcher.create_subscription(
            Clock, f"{ns}/clock", lambda m, ns=ns: ticks[ns].append(m), best_effort
        )
    ex = SingleThreadedExecutor(context=robot1)
    ex.add_node(controller.node)
    ex.add_node(watcher)
    try:
        deadline = time.monotonic() + scaled(DEADLINE_S)
        while min(map(len, ticks.values())) < TICKS and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
        assert min(map(len, ticks.values())) >= TICKS, Path(log.name).read_text()
        assert controller.node.get_clock().now().nanoseconds > 0  # it is on robot1's clock
    finally:
        for p in processes:
            p.send_signal(signal.SIGINT)
        for p in processes:
            try:
                p.wait(timeout=scaled(30))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        handle.unregister()
        ex.shutdown()
        watcher.destroy_node()
        controller.destroy()
        log.close()
    assert not [j for j in jumps if j < 0], f"{len(jumps)} jumps back in time"

    store = get_typestore(Stores.ROS2_JAZZY)
    for ns in ROBOTS:
        prefix = ns.strip("/") + "/"
        with Reader(tmp_path / ns.strip("/")) as reader:
            topics = {c.topic: c for c in reader.connections}
            assert f"{ns}/clock" in topics and "/clock" not in topics, sorted(topics)
            clocks = [
                store.deserialize_cdr(d, "rosgraph_msgs/msg/Clock").clock
                for _, _, d in reader.messages([topics[f"{ns}/clock"]])
            ]
            stamps = np.array([c.sec * 10**9 + c.nanosec for c in clocks])
            assert len(stamps) >= TICKS // 2 and (np.diff(stamps) > 0).all(), ns
            odom = next(reader.messages([topics[f"{ns}/odom"]]))[2]
            odom = store.deserialize_cdr(odom, "nav_msgs/msg/Odometry")
            assert (odom.header.frame_id, odom.child_frame_id) == (
                prefix + "odom",
                prefix + "base_link",
            )
            ps0 = store.deserialize_cdr(
                next(reader.messages([topics[f"{ns}/ps0"]]))[2], "sensor_msgs/msg/Range"
            )
            assert ps0.header.frame_id == prefix + "ps0"
            frames = set()
            for connection, _, data in reader.messages([topics["/tf"], topics["/tf_static"]]):
                for tf in store.deserialize_cdr(data, connection.msgtype).transforms:
                    frames |= {tf.header.frame_id, tf.child_frame_id}
            assert frames and all(f.startswith(prefix) for f in frames), frames
