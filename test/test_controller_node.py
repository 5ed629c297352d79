"""Controller node: one command per sensor set, equal to the core; parameters; real-driver input."""

import json
import math
import signal
import time

import numpy as np
import pytest
from timeouts import scaled

from tmaze_contract import topics as tp
from tmaze_controller.controller import Controller, twist_from_wheel_speeds
from tmaze_controller.genome import GENOME_LENGTH
from tmaze_controller.sensors import (
    accelerometer_input,
    camera_input,
    image_to_grey,
    proximity_input,
)
from tmaze_ros.nodes.controller_node import ControllerNode, main

DISTANCES = [0.004, 0.012, 0.03, 0.07, 0.2, 0.05, 0.02, 0.008]
ACCELERATION = (0.3, -0.2, 9.7)


def genome(seed: int) -> np.ndarray:
    return np.random.default_rng(seed).normal(0.0, 0.3, GENOME_LENGTH)


def spin_until(executor, predicate, timeout: float = 5.0) -> bool:
    """Spin in short slices until `predicate()` holds or `timeout` seconds have passed."""
    deadline = time.monotonic() + scaled(timeout)
    while not predicate() and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)
    return predicate()


def spin_for(executor, duration: float) -> None:
    """Spin for `duration` seconds, serving whatever arrives."""
    deadline = time.monotonic() + duration
    while time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.02)


class Rig:
    """A test node standing in for the simulator: sensor publishers, command subscribers."""

    def __init__(self, context, overrides, command="wheel_velocities"):
        import rclpy
        from geometry_msgs.msg import Twist
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.parameter import Parameter
        from sensor_msgs.msg import Image, Imu, JointState, Range
        from std_msgs.msg import String

        self.types = {"Range": Range, "Imu": Imu, "Image": Image, "String": String}
        self.controller = ControllerNode(
            context=context,
            parameter_overrides=[Parameter(name, value=value) for name, value in overrides.items()],
        )
        self.node = rclpy.create_node("rig", context=context)
        self.range_pubs = [self.node.create_publisher(Range, f"ps{i}", 10) for i in range(8)]
        self.imu_pub = self.node.create_publisher(Imu, "imu", 10)
        self.image_pub = self.node.create_publisher(Image, "camera/image_raw", 10)
        self.event_pub = self.node.create_publisher(String, "task/events", 10)
        self.commands, self.activities = [], []
        command_type = Twist if command == "cmd_vel" else JointState
        self.node.create_subscription(command_type, command, self.commands.append, 10)
        self.node.create_subscription(JointState, "rnn/activity", self.activities.append, 10)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.controller.node)
        self.executor.add_node(self.node)
        publishers = [*self.range_pubs, self.imu_pub, self.image_pub, self.event_pub]
        assert spin_until(
            self.executor,
            lambda: (
                all(p.get_subscription_count() > 0 for p in publishers)
                and self.node.count_publishers(command) > 0
                and self.node.count_publishers("rnn/activity") > 0
            ),
        ), "discovery did not complete"

    def stamp(self, sec: int, nanosec: int):
        stamp = self.types["Imu"]().header.stamp
        stamp.sec, stamp.nanosec = sec, nanosec
        return stamp

    def publish_ranges(self, distances, stamp, min_range=0.0, max_range=0.07):
        for i, distance in enumerate(distances):
            msg = self.types["Range"]()
            msg.header.stamp, msg.header.frame_id = stamp, f"ps{i}"
            msg.radiation_type = msg.INFRARED
            msg.min_range, msg.max_range, msg.range = min_range, max_range, float(distance)
            self.range_pubs[i].publish(msg)

    def publish_imu(self, acceleration, stamp):
        msg = self.types["Imu"]()
        msg.header.stamp = stamp
        a = msg.linear_acceleration
        a.x, a.y, a.z = acceleration
        self.imu_pub.publish(msg)

    def publish_image(self, pixels: np.ndarray, encoding: str, stamp):
        msg = self.types["Image"]()
        msg.header.stamp = stamp
        msg.height, msg.width = pixels.shape[:2]
        msg.encoding = encoding
        msg.step = pixels.strides[0]
        msg.data = pixels.tobytes()
        self.image_pub.publish(msg)

    def publish_set(self, stamp, image):
        self.publish_ranges(DISTANCES, stamp)
        self.publish_imu(ACCELERATION, stamp)
        self.publish_image(image, "mono8", stamp)

    def close(self):
        self.executor.shutdown()
        self.controller.destroy()
        self.node.destroy_node()


def core_step(controller: Controller, image: np.ndarray, encoding: str = "mono8"):
    """What the core computes for the rig's sensor set (ranges travel as float32)."""
    distances = np.array(DISTANCES, dtype=np.float32).astype(np.float64)
    grey = image_to_grey(image, image.shape[1], image.shape[0], encoding)
    return controller.step(
        proximity_input(distances)[None],
        accelerometer_input(np.array(ACCELERATION))[None],
        camera_input(grey)[None],
    )


IMAGE = np.random.default_rng(0).integers(0, 256, (8, 10), dtype=np.uint8)


@pytest.fixture
def rig(ros_context):
    rigs = []

    def make(overrides, command="wheel_velocities"):
        rigs.append(Rig(ros_context, overrides, command))
        return rigs[-1]

    yield make
    for r in rigs:
        r.close()


def test_one_sensor_set_gives_one_command_equal_to_the_core(rig):
    g = genome(1)
    r = rig({"genome": g.tolist()})
    reference = Controller(g)
    stamp = r.stamp(3, 64_000_000)
    r.publish_set(stamp, IMAGE)
    assert spin_until(r.executor, lambda: r.commands and r.activities)
    spin_for(r.executor, 0.2)
    assert len(r.commands) == 1 and len(r.activities) == 1
    wheels, activity = core_step(reference, IMAGE)
    command = r.commands[0]
    assert list(command.name) == list(tp.WHEEL_JOINTS)
    assert np.array_equal(np.array(command.velocity), wheels[0])
    assert (command.header.stamp.sec, command.header.stamp.nanosec) == (3, 64_000_000)
    state = r.activities[0]
    assert list(state.name) == list(tp.NEURON_NAMES) and state.header.stamp == command.header.stamp
    assert np.array_equal(np.array(state.position), activity[0])

    # The same stamp again (the simulator re-sending readings whose answer it lost) is answered
    # with the same command, not a new step; the next stamp is a step, with state.
    r.publish_set(stamp, IMAGE)
    assert spin_until(r.executor, lambda: len(r.commands) == 2)
    spin_for(r.executor, 0.2)
    assert len(r.commands) == 2 and len(r.activities) == 1
    assert r.commands[1] == command
    r.publish_set(r.stamp(3, 128_000_000), IMAGE)
    assert spin_until(r.executor, lambda: len(r.commands) == 3)
    wheels, activity = core_step(reference, IMAGE)
    assert np.array_equal(np.array(r.commands[2].velocity), wheels[0])

    # An episode start zeroes the state: the next step equals a fresh controller's first.
    from std_msgs.msg import String

    r.event_pub.publish(String(data=json.dumps({"event": "episode_start", "step": 0, "seed": 3})))
    assert spin_until(r.executor, lambda: not r.controller.controller.activities.any())
    r.publish_set(r.stamp(0, 0), IMAGE)
    assert spin_until(r.executor, lambda: len(r.commands) == 4)
    wheels, _ = core_step(Controller(g), IMAGE)
    assert np.array_equal(np.array(r.commands[3].velocity), wheels[0])


def test_a_bad_genome_is_refused_and_the_old_one_kept(rig, tmp_path):
    from rclpy.parameter import Parameter

    g = genome(2)
    r = rig({"genome": g.tolist()})
    in_use = r.controller.controller
    results = r.controller.node.set_parameters(
        [
            Parameter("genome", value=[0.0] * (GENOME_LENGTH - 1)),
            Parameter("genome_file", value=str(tmp_path / "missing.npy")),
            Parameter("ablation", value="telepathy"),
        ]
    )
    assert [res.successful for res in results] == [False, False, False]
    assert "7150" in results[0].reason and "got 7149" in results[0].reason
    assert "missing.npy" in results[1].reason and "telepathy" in results[2].reason
    assert r.controller.controller is in_use
    r.publish_set(r.stamp(1, 0), IMAGE)
    assert spin_until(r.executor, lambda: r.commands)
    wheels, _ = core_step(Controller(g), IMAGE)
    assert np.array_equal(np.array(r.commands[0].velocity), wheels[0])

    # A good genome is taken at run time.
    other = genome(3)
    (result,) = r.controller.node.set_parameters([Parameter("genome", value=other.tolist())])
    assert result.successful and r.controller.controller is not in_use
    r.publish_set(r.stamp(2, 0), IMAGE)
    assert spin_until(r.executor, lambda: len(r.commands) == 2)
    wheels, _ = core_step(Controller(other), IMAGE)
    assert np.array_equal(np.array(r.commands[1].velocity), wheels[0])


def test_real_driver_messages_give_a_finite_cmd_vel(rig):
    """Free-running, as on the robot: every sensor has its own stamp, 640 x 480 rgb8 camera."""
    g = genome(4)
    r = rig({"genome": g.tolist(), "command_interface": "cmd_vel", "lockstep": False}, "cmd_vel")
    rgb = np.random.default_rng(5).integers(0, 256, (480, 640, 3), dtype=np.uint8)
    # The e-puck driver's Range: min 0.009 m, max 0.025 m, and values beyond both ends.
    readings = [0.004, 0.009, 0.017, 0.025, 0.04, -0.002, math.inf, 0.03]
    for i, distance in enumerate(readings):
        stamp = r.stamp(10, 1_000_000 * i)
        msg = r.types["Range"]()
        msg.header.stamp, msg.header.frame_id = stamp, f"ps{i}"
        msg.radiation_type, msg.min_range, msg.max_range = msg.INFRARED, 0.009, 0.025
        msg.range = distance
        r.range_pubs[i].publish(msg)
    r.publish_imu((0.1, 0.0, 9.81), r.stamp(10, 9_000_000))
    r.publish_image(rgb, "rgb8", r.stamp(10, 10_000_000))
    assert spin_until(r.executor, lambda: r.commands and r.activities)
    twist = r.commands[0]
    values = [twist.linear.x, twist.linear.y, twist.linear.z, twist.angular.x, twist.angular.y]
    assert all(math.isfinite(v) for v in [*values, twist.angular.z])
    assert values[1:] == [0.0, 0.0, 0.0, 0.0]
    wheels, _ = Controller(g).step(
        proximity_input(np.array(readings, dtype=np.float32).astype(np.float64))[None],
        accelerometer_input(np.array([0.1, 0.0, 9.81]))[None],
        camera_input(image_to_grey(rgb, 640, 480, "rgb8"))[None],
    )
    linear, angular = twist_from_wheel_speeds(wheels[0])
    assert twist.linear.x == linear and twist.angular.z == angular
    assert (r.activities[0].header.stamp.sec, r.activities[0].header.stamp.nanosec) == (
        10,
        10_000_000,
    )


def test_without_a_genome_nothing_is_published_and_reset_service_works(rig):
    from std_srvs.srv import Trigger

    r = rig({})
    assert r.controller.controller is None
    r.publish_set(r.stamp(1, 0), IMAGE)
    spin_for(r.executor, 0.3)
    assert r.commands == [] and r.activities == []
    client = r.node.create_client(Trigger, "/tmaze_controller/reset")
    assert spin_until(r.executor, client.service_is_ready)
    future = client.call_async(Trigger.Request())
    assert spin_until(r.executor, future.done) and future.result().success


def test_help_does_not_start_ros(capsys):
    handlers = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)
    with pytest.raises(SystemExit) as exit_info:
        main(["--help"])
    assert exit_info.value.code == 0
    # the start-up handlers are gone again: this process's signals are its own
    assert (signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGTERM)) == handlers
    assert "--ros-args" in capsys.readouterr().out
