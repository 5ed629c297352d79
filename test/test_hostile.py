"""No message ends a node: regression tests of the failures that once did, and a fuzz test.

Simulator, controller and recorder run in lockstep on one private context, spun in this
thread, so an exception escaping any callback would escape `spin_once` here and fail the test
(the way it ended the node's process). A hostile node publishes, on every topic those nodes
subscribe to, non-finite and extreme numbers, wrong sizes and encodings, deeply nested and huge
strings and floods; the nodes must stay up, their loop must keep running, and what they publish
must stay finite.
"""

from __future__ import annotations

import json
import math
import threading
import time
from functools import partial
from types import SimpleNamespace
from typing import ClassVar

import numpy as np
import pytest

rclpy = pytest.importorskip("rclpy")
from geometry_msgs.msg import Twist  # noqa: E402
from nav_msgs.msg import Odometry  # noqa: E402
from rcl_interfaces.srv import SetParameters  # noqa: E402
from rclpy.executors import SingleThreadedExecutor  # noqa: E402
from rclpy.parameter import Parameter  # noqa: E402
from rclpy.qos import QoSProfile, ReliabilityPolicy  # noqa: E402
from rosbags.rosbag2 import Reader  # noqa: E402
from rosgraph_msgs.msg import Clock  # noqa: E402
from sensor_msgs.msg import Image, Imu, JointState, Range  # noqa: E402
from std_msgs.msg import String  # noqa: E402
from std_srvs.srv import Trigger  # noqa: E402
from timeouts import scaled  # noqa: E402

import tmaze_ros.nodes.sim_node as sim_module  # noqa: E402
from tmaze_analysis.bag import read_bag  # noqa: E402
from tmaze_contract import topics as T  # noqa: E402, N812
from tmaze_evolver.ga import initial_population  # noqa: E402
from tmaze_ros.nodes.controller_node import ControllerNode  # noqa: E402
from tmaze_ros.nodes.recorder_node import Recorder  # noqa: E402
from tmaze_ros.nodes.sim_node import SimNode  # noqa: E402

GENOME = initial_population(1, 7150, np.random.default_rng(8), scale=0.5)[0]
SEED = 7
BIG = 1.0e308
F32_MAX = 3.4028234e38
HUGE_TEXT = "x" * 200_000


pytestmark = pytest.mark.slow  # ROS graphs under hostile messages


def spin_until(executor, predicate, timeout=10.0):
    deadline = time.monotonic() + scaled(timeout)
    while time.monotonic() < deadline and not predicate():
        executor.spin_once(timeout_sec=0.01)
    return predicate()


def spin_for(executor, seconds):
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.01)


def set_stamp(msg, sec, nanosec=0):
    stamp = msg.clock if isinstance(msg, Clock) else msg.header.stamp
    stamp.sec, stamp.nanosec = sec, nanosec
    return msg


class Hostile:
    """Publishers on every topic the simulator, controller and recorder subscribe to."""

    TOPICS: ClassVar[dict[str, type]] = {
        **{f"ps{i}": Range for i in range(8)},
        "imu": Imu,
        "camera/image_raw": Image,
        "task/events": String,
        "wheel_velocities": JointState,
        "cmd_vel": Twist,
        "odom": Odometry,
        "rnn/activity": JointState,
    }

    def __init__(self, context):
        self.node = rclpy.create_node("hostile", context=context)
        self.pubs = {t: self.node.create_publisher(m, t, 1000) for t, m in self.TOPICS.items()}
        clock_qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
        self.pubs["/clock"] = self.node.create_publisher(Clock, "/clock", clock_qos)

    def matched(self):
        return all(p.get_subscription_count() > 0 for p in self.pubs.values())


@pytest.fixture
def graph(ros_context, tmp_path):
    sim = SimNode(
        context=ros_context,
        parameter_overrides=[
            Parameter("trial_seed", value=SEED),
            Parameter("max_steps", value=400),
            Parameter("autostart", value=False),
        ],
    )
    ctl = ControllerNode(
        context=ros_context, parameter_overrides=[Parameter("genome", value=GENOME.tolist())]
    )
    recorder = Recorder(ros_context, tmp_path / "bag")
    hostile = Hostile(ros_context)
    ex = SingleThreadedExecutor(context=ros_context)
    for n in (sim.node, ctl.node, hostile.node):
        ex.add_node(n)
    # The recorder on an executor of its own, as in a process of its own: on this one it would
    # hold up the loop while it drains the 1000-deep queues of a flood. Whatever escapes its
    # callbacks is kept and fails the test.
    recorder_errors: list[BaseException] = []
    recorder_ex = SingleThreadedExecutor(context=ros_context)
    recorder_ex.add_node(recorder.node)
    stop = threading.Event()

    def spin_recorder() -> None:
        while not stop.is_set():
            try:
                recorder_ex.spin_once(timeout_sec=0.05)
            except Exception as exc:  # an escaped callback error: the failure
                recorder_errors.append(exc)

    thread = threading.Thread(target=spin_recorder, daemon=True)
    thread.start()
    assert spin_until(
        ex,
        lambda: (
            hostile.matched()
            and sim.node.count_subscribers("ps0") >= 2
            and sim.node.count_publishers("wheel_velocities") >= 2
        ),
    )

    def close_recorder() -> None:
        stop.set()
        thread.join(timeout=scaled(5))
        recorder.close()

    g = SimpleNamespace(
        sim=sim, ctl=ctl, recorder=recorder, hostile=hostile, ex=ex, close_recorder=close_recorder
    )
    try:
        yield g
    finally:
        close_recorder()
        recorder_ex.shutdown()
        ex.shutdown()
        for n in (sim.node, ctl.node, hostile.node):
            n.destroy_node()
    assert not recorder_errors, recorder_errors


def ranges(stamp_sec, stamp_ns):
    out = []
    for value in (math.nan, math.inf, -math.inf, F32_MAX, -F32_MAX, 0.0):
        m = Range(range=value)
        out.append(set_stamp(m, stamp_sec, stamp_ns))
    out.append(set_stamp(Range(range=0.01), -(2**31), 2**32 - 1))
    m = Range(range=0.01)
    m.header.frame_id = HUGE_TEXT
    out.append(set_stamp(m, 2**31 - 1, 999_999_999))
    return out


def imus(stamp_sec, stamp_ns):
    out = []
    for value in (math.nan, math.inf, -math.inf, BIG, -BIG):
        m = Imu()
        a = m.linear_acceleration
        a.x, a.y, a.z = value, -value, value
        m.orientation.w = value
        out.append(set_stamp(m, stamp_sec, stamp_ns))
    return out


def images(stamp_sec, stamp_ns):
    def image(width, height, encoding, data, step=None):
        m = Image(width=width, height=height, encoding=encoding, data=data)
        m.step = width if step is None else step
        return set_stamp(m, stamp_sec, stamp_ns)

    return [
        image(10, 8, "mono8", b""),  # too short
        image(10, 8, "mono8", bytes(81)),  # one byte too many
        image(0, 0, "mono8", b""),
        image(2**32 - 1, 2**32 - 1, "mono8", bytes(80)),
        image(10, 8, "mono8", bytes(80), step=2**32 - 1),
        image(10, 8, "mono8", bytes(80), step=1),  # step shorter than a row
        image(10, 8, "16UC1", bytes(160)),
        image(10, 8, "", bytes(80)),
        image(10, 8, HUGE_TEXT, bytes(80)),
        image(640, 480, "rgb8", bytes(640 * 480 * 3)),  # valid and large
        image(1, 1_000_000, "mono8", bytes(1_000_000)),
    ]


def events():
    texts = [
        "[" * 2000,  # failure 2: RecursionError in json
        "{" * 50_000,
        '{"a":' * 1000 + "1" + "}" * 1000,
        HUGE_TEXT,
        "not json",
        "[]",
        "null",
        "1e999",
        '"\\ud800"',
        json.dumps({"event": "episode_start", "seed": -1, "stamp_ns": "x"}),
        json.dumps({"event": "episode_start", "seed": 10**40, "stamp_ns": 10**40}),
        json.dumps({"event": "episode_start", "seed": True, "stamp_ns": 1.5}),
        json.dumps({"event": ["episode_start"], "step": -5}),
        json.dumps({"event": "episode_end", "step": 10**30, "steps": "many"}),
        json.dumps({"event": "reward", "step": 2**70, "arm": None}),
    ]
    return [String(data=t) for t in texts]


def wheel_commands(stamp_sec, stamp_ns):
    def joints(velocity, names=("left_wheel_joint", "right_wheel_joint"), sec=0, ns=0):
        m = JointState(name=list(names), velocity=list(velocity))
        return set_stamp(m, sec, ns)

    out = [
        joints([]),
        joints([math.nan, math.nan]),
        joints([math.inf, -math.inf]),
        joints([BIG, -BIG]),
        joints([0.0] * 1000),
        joints([1.0], names=["left_wheel_joint"]),
        joints([1.0, 1.0], names=["a", "b"]),
        joints([1.0, 1.0], names=[HUGE_TEXT, "b"]),
        joints([1.0, 1.0], names=[]),
        joints([BIG, BIG], sec=stamp_sec, ns=stamp_ns),  # answers the current readings
        joints([math.nan, 1.0], sec=stamp_sec, ns=stamp_ns),
        joints([2.0, 2.0], sec=-(2**31), ns=2**32 - 1),
    ]
    m = joints([1.0, 1.0])
    m.position, m.effort = [math.nan] * 100_000, [BIG] * 10
    out.append(m)
    return out


def twists():
    out = []
    for value in (BIG, -BIG, math.nan, math.inf, -math.inf):
        m = Twist()
        m.linear.x, m.linear.y, m.angular.z, m.angular.x = value, value, value, -value
        out.append(m)
    return out


def recorded_only(stamp_sec, stamp_ns):
    odoms = []
    for value in (math.nan, math.inf, BIG):
        m = Odometry()
        m.pose.pose.position.x = m.pose.pose.orientation.w = value
        odoms.append(set_stamp(m, stamp_sec, stamp_ns))
    odoms.append(set_stamp(Odometry(), -1, 0))
    activities = [
        set_stamp(JointState(position=[1.0, 2.0, 3.0]), stamp_sec, stamp_ns),
        set_stamp(JointState(position=[math.nan] * 50), stamp_sec, stamp_ns),
        set_stamp(JointState(position=[BIG] * 100_000), -5, 0),
    ]
    clocks = [set_stamp(Clock(), -(2**31), 0), set_stamp(Clock(), 2**31 - 1, 2**32 - 1)]
    return (
        [("odom", m) for m in odoms]
        + [("rnn/activity", m) for m in activities]
        + [("/clock", m) for m in clocks]
    )


def hostile_inputs(sim):
    """(topic, message) pairs; the sensor readings carry the current readings' stamp, so that
    they land in the set the controller is collecting."""
    sec, ns = divmod(sim.time_ns, 10**9)
    pairs = [(f"ps{i % 8}", m) for i, m in enumerate(ranges(sec, ns))]
    pairs += [("imu", m) for m in imus(sec, ns)]
    pairs += [("camera/image_raw", m) for m in images(sec, ns)]
    pairs += [("task/events", m) for m in events()]
    pairs += [("wheel_velocities", m) for m in wheel_commands(sec, ns)]
    pairs += [("cmd_vel", m) for m in twists()]
    return pairs + recorded_only(sec, ns)


def assert_outputs_finite(g):
    r = g.sim.readings
    for name in ("accel", "pose", "twist"):
        assert np.isfinite(getattr(r, name)).all(), name
    assert not np.isnan(r.ranges).any()
    assert all(np.isfinite(w).all() for w in g.ctl._answers.values())
    assert np.isfinite(g.ctl.controller.activities).all()


def run_episode(g, max_steps=120, timeout=60.0):
    g.sim.node.set_parameters([Parameter("max_steps", value=max_steps)])
    g.sim.start_episode(SEED)
    assert spin_until(g.ex, lambda: not g.sim.running, timeout=timeout), "the episode hung"
    return g.sim.last_outcome


def all_done(futures: list) -> bool:
    return all(f.done() for f in futures)


def test_fuzz_every_subscribed_topic(graph):
    """Hostile messages on every topic, then floods, in the middle of a lockstep episode: no
    callback escapes, the episode ends, the next one runs normally, outputs stay finite, and
    the bag still reads (rosbags and our reader)."""
    g = graph
    g.sim.start_episode(SEED)
    assert spin_until(g.ex, lambda: g.sim.sim.task.steps[0] >= 20)
    tried = 0
    for topic, msg in hostile_inputs(g.sim):
        g.hostile.pubs[topic].publish(msg)
        tried += 1
        for _ in range(4):  # its callbacks, and the lockstep loop's, before the next one
            g.ex.spin_once(timeout_sec=0.002)
    # Floods, 1 s at 1000 Hz each: valid commands with stamps that answer nothing, and stray
    # readings. While it lasts a flood can push the controller's answer out of the simulator's
    # queue again and again (and all nodes share this thread); once it ends, the re-sent
    # readings and the re-sent answer must get the loop going again.
    flood = JointState(name=["left_wheel_joint", "right_wheel_joint"], velocity=[6.0, -3.0])
    stray = Range(range=0.02)
    start = time.monotonic()
    for k in range(1000):
        g.hostile.pubs["wheel_velocities"].publish(set_stamp(flood, 1000 + k))
        g.hostile.pubs[f"ps{k % 8}"].publish(set_stamp(stray, 5000 + k // 8))
        while time.monotonic() < start + (k + 1) / 1000:
            g.ex.spin_once(timeout_sec=0.0005)
    tried += 2
    assert spin_until(g.ex, lambda: not g.sim.running, timeout=60), "the episode hung"
    # A burst of 150 asynchronous resets: every one answered (the client's queue must hold all
    # the answers too: rclpy's default keeps 10).
    # The controller's reset the same (it kept rclpy's 10 and dropped part of a burst).
    for service in ("/tmaze_sim/reset_episode", "/tmaze_controller/reset"):
        client = g.hostile.node.create_client(
            Trigger, service, qos_profile=QoSProfile(depth=T.SERVICE_QUEUE_DEPTH)
        )
        assert client.wait_for_service(timeout_sec=scaled(5))
        futures = [client.call_async(Trigger.Request()) for _ in range(150)]
        assert spin_until(g.ex, partial(all_done, futures), timeout=30), service
        assert all(f.result().success for f in futures)
    tried += 1
    print(f"hostile inputs tried: {tried}")

    outcome = run_episode(g)
    assert outcome.steps == 120
    assert_outputs_finite(g)
    warnings = g.sim.log.counts | g.ctl.log.counts | g.recorder.log.counts
    assert warnings["wheel_velocities"] and warnings["cmd_vel lockstep"]
    assert warnings["task/events"] and warnings["camera/image_raw"]
    # The recorder (on its own thread) may still be draining the floods: wait until it is done.
    counts: dict[str, int] = {}
    while counts != g.recorder.message_counts:
        counts = g.recorder.message_counts
        spin_for(g.ex, 0.5)
    g.close_recorder()
    with Reader(g.recorder.bag.path) as reader:
        assert reader.message_count > 1000
    trials = read_bag(g.recorder.bag.path)
    assert trials[-1].complete and trials[-1].n_steps == 120


def test_an_overflowing_cmd_vel_does_not_end_a_free_running_sim(ros_context):
    """Failure 1: cmd_vel linear.x = 1e308 overflowed the wheel conversion and BatchSimulator.step
    raised out of spin_once."""
    sim = SimNode(
        context=ros_context,
        parameter_overrides=[
            Parameter("lockstep", value=False),
            Parameter("real_time_factor", value=20.0),
        ],
    )
    pub_node = rclpy.create_node("driver", context=ros_context)
    pub = pub_node.create_publisher(Twist, "cmd_vel", 10)
    pub_node.create_subscription(String, "task/events", lambda m: None, 10)  # autostart: a listener
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(sim.node)
    ex.add_node(pub_node)
    try:
        assert spin_until(ex, lambda: pub.get_subscription_count() > 0)
        assert spin_until(ex, lambda: sim.running)
        twist = Twist()
        twist.linear.x = BIG
        pub.publish(twist)
        t0 = sim.time_ns
        spin_for(ex, 0.5)
        assert sim.time_ns > t0 + 10 * sim_module.CONTROL_PERIOD_NS  # still stepping
        assert sim.log.counts["cmd_vel"] == 1 and not sim.command.any()
        twist.linear.x = 0.05
        pub.publish(twist)
        assert spin_until(ex, lambda: sim.command[0] > 0)  # and obeys the next good command
    finally:
        ex.shutdown()
        sim.node.destroy_node()
        pub_node.destroy_node()


def test_a_deeply_nested_event_does_not_end_controller_or_recorder(graph):
    """Failure 2: a task/events String of 2000 '[' raised RecursionError in the parsers."""
    g = graph
    for _ in range(3):
        g.hostile.pubs["task/events"].publish(String(data="[" * 2000))
    spin_for(g.ex, 0.3)
    assert g.ctl.log.counts["task/events"] == 3 and g.recorder.log.counts["/task/events"] == 3
    assert run_episode(g, max_steps=30).steps == 30


def test_lockstep_recovers_when_the_answer_is_lost(graph, monkeypatch):
    """Failure 3: a flood pushed the controller's answer out of the simulator's queue, and the
    controller ignored the re-sent readings, so sim time froze for good. Here the answer is
    pushed out deterministically: the controller answers, then more stray commands than the
    simulator's queue holds (T.INPUT_QUEUE_DEPTH) arrive before it takes its queue."""
    g = graph
    monkeypatch.setattr(sim_module, "LOCKSTEP_RESEND_S", 0.1)
    sim_ex = SingleThreadedExecutor(context=g.sim.node.context)
    g.ex.remove_node(g.sim.node)
    sim_ex.add_node(g.sim.node)
    try:
        g.sim.node.set_parameters([Parameter("max_steps", value=50)])
        g.sim.start_episode(SEED)
        stamp = g.sim.time_ns
        sec, ns = divmod(stamp, 10**9)
        assert spin_until(g.ex, lambda: g.ctl._last_stamp_ns == stamp)  # answered, not taken
        flood = JointState(name=["left_wheel_joint", "right_wheel_joint"], velocity=[1.0, 1.0])
        for k in range(T.INPUT_QUEUE_DEPTH + 30):
            g.hostile.pubs["wheel_velocities"].publish(set_stamp(flood, sec + 100 + k, ns))
        spin_for(sim_ex, 0.5)
        assert g.sim.time_ns == stamp  # the answer was lost: no step
        deadline = time.monotonic() + scaled(60)  # first the strays are drained, one per spin_once
        while g.sim.running and time.monotonic() < deadline:
            sim_ex.spin_once(timeout_sec=0.005)
            g.ex.spin_once(timeout_sec=0.005)
        assert not g.sim.running and g.sim.last_outcome.steps == 50
        assert g.ctl.log.counts["resent"] >= 1
    finally:
        sim_ex.remove_node(g.sim.node)
        sim_ex.shutdown()
        g.ex.add_node(g.sim.node)


def test_unanswered_readings_are_sent_again_with_a_warning(ros_context, monkeypatch):
    monkeypatch.setattr(sim_module, "LOCKSTEP_RESEND_S", 0.05)
    sim = SimNode(context=ros_context)  # lockstep, no controller
    listener = rclpy.create_node("listener", context=ros_context)
    odom = []
    listener.create_subscription(Odometry, "odom", odom.append, 50)
    listener.create_subscription(String, "task/events", lambda m: None, 10)  # autostart: a listener
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(sim.node)
    ex.add_node(listener)
    try:
        assert spin_until(ex, lambda: sim.running)
        assert spin_until(ex, lambda: sim.log.counts.get("unanswered", 0) >= 1)
        assert len(odom) >= 3 and len({m.header.stamp.nanosec for m in odom}) == 1
    finally:
        ex.shutdown()
        sim.node.destroy_node()
        listener.destroy_node()


@pytest.mark.parametrize(
    "name, value, reason",
    [
        ("max_steps", 0, "range"),
        ("max_steps", 10**9, "range"),
        ("real_time_factor", 5.0, "read-only"),
        ("lockstep", False, "read-only"),
        ("autostart", False, "read-only"),
        ("trial_seed", -1, "range"),
        ("command_timeout", 0.0, "range"),
    ],
)
def test_parameters_a_running_sim_would_ignore_or_cannot_use_are_refused(
    graph, name, value, reason
):
    g = graph
    client = g.hostile.node.create_client(SetParameters, "/tmaze_sim/set_parameters")
    assert client.wait_for_service(timeout_sec=scaled(5))
    request = SetParameters.Request(parameters=[Parameter(name, value=value).to_parameter_msg()])
    future = client.call_async(request)
    assert spin_until(g.ex, future.done)
    (result,) = future.result().results
    assert not result.successful
    assert reason in result.reason.lower() or (reason == "range" and "bound" in result.reason)


def test_out_of_range_start_up_parameters_are_refused(ros_context):
    from rclpy.exceptions import ParameterException

    with pytest.raises(ParameterException):
        SimNode(context=ros_context, parameter_overrides=[Parameter("real_time_factor", value=0.0)])
