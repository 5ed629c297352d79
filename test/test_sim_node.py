"""The simulator node on a private ROS context: topics, lockstep, bad commands, and the
ROS closed loop agreeing with the fast evaluator bit for bit."""

import json
import time
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from lockstep_nodes import lockstep_nodes  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import Image, Imu, JointState, Range  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from timeouts import scaled  # noqa: E402

from tmaze_controller.genome import load_genome  # noqa: E402
from tmaze_evolver.fast import FastEvaluator  # noqa: E402
from tmaze_evolver.ga import initial_population  # noqa: E402
from tmaze_ros.nodes.sim_node import SimNode  # noqa: E402
from tmaze_sim.task_config import TASK_PRESETS  # noqa: E402

REPO = Path(__file__).resolve().parents[1]


def stamp_ns(msg):
    s = msg.header.stamp if hasattr(msg, "header") else msg.clock
    return s.sec * 10**9 + s.nanosec


class Probe:
    """A test node recording every sim topic by stamp."""

    def __init__(self, context):
        self.node = rclpy.create_node("probe", context=context)
        self.got: dict[str, list] = {}
        topics = {f"ps{i}": Range for i in range(8)}
        topics |= {"imu": Imu, "camera/image_raw": Image, "odom": Odometry, "task/events": String}
        for name, typ in topics.items():
            self.node.create_subscription(typ, name, lambda m, n=name: self._add(n, m), 50)
        best_effort = QoSProfile(depth=50, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.node.create_subscription(
            Clock, "/clock", lambda m: self._add("/clock", m), best_effort
        )
        self.wheels = self.node.create_publisher(JointState, "wheel_velocities", 10)

    def _add(self, name, msg):
        self.got.setdefault(name, []).append(msg)

    def stamps(self, name):
        return [stamp_ns(m) for m in self.got.get(name, [])]

    def command(self, stamp, velocity):
        m = JointState()
        m.header.stamp.sec, m.header.stamp.nanosec = stamp // 10**9, stamp % 10**9
        m.name = ["left_wheel_joint", "right_wheel_joint"]
        m.velocity = list(velocity)
        self.wheels.publish(m)


def spin_until(executor, predicate, timeout=5.0):
    deadline = time.monotonic() + scaled(timeout)
    while time.monotonic() < deadline and not predicate():
        executor.spin_once(timeout_sec=0.02)
    return predicate()


@pytest.fixture
def graph(ros_context):
    probe = Probe(ros_context)
    sim = SimNode(context=ros_context, parameter_overrides=[Parameter("trial_seed", value=4)])
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(probe.node)
    ex.add_node(sim.node)
    yield ex, probe, sim
    ex.shutdown()
    sim.node.destroy_node()
    probe.node.destroy_node()


def test_every_sensor_topic_arrives_with_one_stamp_and_the_clock(graph):
    ex, probe, _ = graph
    names = [f"ps{i}" for i in range(8)] + ["imu", "camera/image_raw", "odom", "/clock"]
    assert spin_until(ex, lambda: all(probe.got.get(n) for n in names))
    first = {n: probe.stamps(n)[0] for n in names}
    assert len(set(first.values())) == 1, first
    img = probe.got["camera/image_raw"][0]
    assert (img.width, img.height, img.encoding, len(img.data)) == (10, 8, "mono8", 80)
    assert abs(probe.got["imu"][0].linear_acceleration.z - 9.81) < 0.3
    assert probe.got["ps0"][0].radiation_type == Range.INFRARED


def test_lockstep_waits_for_the_command_answering_the_readings(graph):
    ex, probe, _ = graph
    assert spin_until(ex, lambda: probe.got.get("odom"))
    t0 = probe.stamps("odom")[0]
    spin_until(ex, lambda: False, timeout=0.7)  # no command: the world must not advance
    assert set(probe.stamps("odom")) == {t0}
    probe.command(t0 + 1, [1.0, 1.0])  # a stale stamp does not count
    spin_until(ex, lambda: False, timeout=0.2)
    assert set(probe.stamps("odom")) == {t0}
    probe.command(t0, [6.0, 6.0])
    assert spin_until(ex, lambda: t0 + 64_000_000 in probe.stamps("odom"))
    assert spin_until(ex, lambda: t0 + 64_000_000 in probe.stamps("/clock"))


def test_a_nan_command_is_refused_and_stops_the_wheels(graph):
    ex, probe, sim = graph
    assert spin_until(ex, lambda: probe.got.get("odom"))
    t0 = probe.stamps("odom")[0]
    pose0 = sim.readings.pose[0].copy()
    probe.command(t0, [float("nan"), 2.0])
    assert spin_until(ex, lambda: t0 + 64_000_000 in probe.stamps("odom"))
    assert np.allclose(sim.readings.pose[0], pose0, atol=1e-9)  # wheels stopped
    probe.command(t0 + 64_000_000, [1.0, 2.0, 3.0])  # wrong length: refused too
    assert spin_until(ex, lambda: t0 + 128_000_000 in probe.stamps("odom"))
    probe.command(t0 + 128_000_000, [6.0, 6.0])  # and the node still drives afterwards
    assert spin_until(ex, lambda: t0 + 192_000_000 in probe.stamps("odom"))
    assert sim.readings.twist[0, 0] > 0.05


def test_ros_lockstep_equals_the_fast_evaluator(ros_context):
    """Two random genomes, one trial seed: the sim and controller nodes in lockstep give the
    fast evaluator's fitness, step count and final pose exactly."""
    genomes = initial_population(2, 7150, np.random.default_rng(3), scale=0.5)
    seed, steps = 11, 160
    fast = FastEvaluator(nthread=1)
    outcomes, _ = fast.run(genomes, np.array([seed]), steps)
    final_poses = fast.simulator(2, steps).readings.pose.copy()
    ex = SingleThreadedExecutor(context=ros_context)
    events = []
    for k in range(2):
        sim, ctl = lockstep_nodes(ros_context, genomes[k], seed, steps)
        listener = rclpy.create_node("listener", context=ros_context)
        listener.create_subscription(
            String, "task/events", lambda m: events.append(json.loads(m.data)), 50
        )
        for n in (sim.node, ctl.node, listener):
            ex.add_node(n)
        spin_until(ex, lambda s=sim: s.node.count_subscribers("ps0") > 0)
        sim.start_episode(seed)
        assert spin_until(ex, lambda s=sim: not s.running, timeout=60)
        # the reflex runs in the controller node: the sim cannot report how often it acted
        assert outcomes[k].reflex_active_fraction is not None
        assert sim.last_outcome == replace(outcomes[k], reflex_active_fraction=None)
        assert np.array_equal(sim.readings.pose[0], final_poses[k])
        ends = lambda k=k: [e["event"] for e in events].count("episode_end") == k + 1  # noqa: E731
        assert spin_until(ex, ends, timeout=5)
        for n in (sim.node, listener):
            ex.remove_node(n)
            n.destroy_node()
        ex.remove_node(ctl.node)
        ctl.destroy()
    ex.shutdown()


def test_ros_lockstep_equals_the_fast_evaluator_in_the_task_it_is_given(ros_context):
    """A bundled memory-task agent, with the sim and controller nodes given the memory task and
    one knob set on top (`task`, `task_set`): the fast evaluator's outcome and final pose in that
    task exactly, where the paper task ends elsewhere (the task reached both nodes)."""
    genome = load_genome(REPO / "config" / "agents" / "memory" / "run_0" / "agent_genome.json")
    seed, steps = 2, 600
    task = replace(TASK_PRESETS["memory"], ir_noise_scale=0.5)
    fast = FastEvaluator(nthread=1, task=task)
    (want,), _ = fast.run(genome[None], np.array([seed]), steps)
    pose = fast.simulator(1, steps).readings.pose[0].copy()
    paper = FastEvaluator(nthread=1)
    paper.run(genome[None], np.array([seed]), steps)
    assert not np.array_equal(paper.simulator(1, steps).readings.pose[0], pose)
    parameters = [
        Parameter("task", value="memory"),
        Parameter("task_set", value=["ir_noise_scale=0.5"]),
    ]
    sim, ctl = lockstep_nodes(ros_context, genome, seed, steps, parameters)
    assert sim.task == task == ctl.task
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (sim.node, ctl.node):
        ex.add_node(n)
    try:
        spin_until(ex, lambda: sim.node.count_subscribers("ps0") > 0)
        sim.start_episode(seed)
        assert spin_until(ex, lambda: not sim.running, timeout=120)
        assert sim.last_outcome == replace(want, reflex_active_fraction=None)
        assert np.array_equal(sim.readings.pose[0], pose)
    finally:
        ex.shutdown()
        sim.node.destroy_node()
        ctl.destroy()


def test_a_bad_task_parameter_refuses_the_start(ros_context):
    for parameters, message in (
        ([Parameter("task", value="maze")], "no such task"),
        ([Parameter("task_set", value=["repeat_penalty=x"])], "task_set repeat_penalty=x"),
    ):
        with pytest.raises(ValueError, match=message):
            SimNode(context=ros_context, parameter_overrides=parameters)
