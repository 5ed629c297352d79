"""A real e-puck end to end: controller_node, started from config/epuck_real.yaml as a user would
start it, against a stand-in for the epuck_ros2 driver and camera (their topic names, types,
QoS, frame ids, rates; the camera publishes only while someone subscribes). The robot must
drive once images come, stop when the driver goes silent, and stop when the controller is
interrupted (the driver has no cmd_vel watchdog).

Latencies are printed, not asserted (speed belongs to `tmaze bench`); the waits below are
deadlines for the test, not speed requirements."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
from timeouts import scaled

rclpy = pytest.importorskip("rclpy")
from tf_frames import bag_frames, unreachable  # noqa: E402

from tmaze_contract.cdr import typestore  # noqa: E402

REPO = Path(__file__).resolve().parents[1]
DRIVER_PERIOD_S = 0.064  # the driver's PERIOD_MS
CAMERA_PERIOD_S = 0.1  # the camera's default framerate, 10
WIDTH, HEIGHT = 640, 480
DEADLINE_S = 30.0


pytestmark = pytest.mark.slow  # a stand-in e-puck driver process


class StandInDriver:
    """epuck_ros2's driver and camera: ps0..ps7 (Range, INFRARED, 0.009..0.025 m) and imu every
    64 ms, image_raw (rgb8 640x480) at 10 Hz while subscribed; depth-1 reliable publishers and a
    depth-1 cmd_vel subscription, as the C++ nodes create them."""

    def __init__(self, context, namespace=""):
        from geometry_msgs.msg import Twist
        from nav_msgs.msg import Odometry
        from rclpy.executors import SingleThreadedExecutor
        from sensor_msgs.msg import Image, Imu, Range

        self.Range, self.Imu, self.Image, self.Odometry = Range, Imu, Image, Odometry
        # odometry from the commands, from where the robot was switched on, as the driver's
        self.pose = np.zeros(3)
        self.odom = None
        self.node = rclpy.create_node("epuck_driver", namespace=namespace, context=context)
        self.ranges = [self.node.create_publisher(Range, f"ps{i}", 1) for i in range(8)]
        self.imu = self.node.create_publisher(Imu, "imu", 1)
        self.odom = self.node.create_publisher(Odometry, "odom", 1)
        self.image = self.node.create_publisher(Image, "image_raw", 1)
        self.commands: list[tuple[float, Twist]] = []
        self.node.create_subscription(
            Twist, "cmd_vel", lambda m: self.commands.append((time.monotonic(), m)), 1
        )
        self.sensors_on = True
        self.camera_on = False
        self.first_image: float | None = None
        rng = np.random.default_rng(0)
        self.pixels = rng.integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8).tobytes()
        self.node.create_timer(DRIVER_PERIOD_S, self._sensors)
        self.node.create_timer(CAMERA_PERIOD_S, self._camera)
        self.executor = SingleThreadedExecutor(context=context)
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def _spin(self):
        while not self._stop.is_set():
            self.executor.spin_once(timeout_sec=0.02)

    def _sensors(self):
        if not self.sensors_on:
            return
        stamp = self.node.get_clock().now().to_msg()
        for i, pub in enumerate(self.ranges):
            m = self.Range()
            m.header.stamp, m.header.frame_id = stamp, f"ps{i}"
            m.radiation_type = self.Range.INFRARED
            m.min_range, m.max_range, m.field_of_view = 0.009, 0.025, float(np.deg2rad(15))
            m.range = 0.025 if i not in (0, 7) else 0.02
            pub.publish(m)
        imu = self.Imu()
        imu.header.stamp = stamp
        imu.linear_acceleration.z = 9.81
        self.imu.publish(imu)
        if self.commands:
            twist = self.commands[-1][1]
            x, y, yaw = self.pose
            v, w = twist.linear.x, twist.angular.z
            self.pose = np.array(
                [x + v * np.cos(yaw) * DRIVER_PERIOD_S, y + v * np.sin(yaw) * DRIVER_PERIOD_S, yaw]
            )
            self.pose[2] += w * DRIVER_PERIOD_S
        odom = self.Odometry()
        odom.header.stamp, odom.header.frame_id, odom.child_frame_id = stamp, "odom", "base_link"
        odom.pose.pose.position.x, odom.pose.pose.position.y = map(float, self.pose[:2])
        odom.pose.pose.orientation.z = float(np.sin(self.pose[2] / 2))
        odom.pose.pose.orientation.w = float(np.cos(self.pose[2] / 2))
        self.odom.publish(odom)

    def _camera(self):
        if not (self.sensors_on and self.camera_on and self.image.get_subscription_count()):
            return
        m = self.Image()
        m.header.stamp = self.node.get_clock().now().to_msg()
        m.header.frame_id = "pipuck_image_raw"
        m.height, m.width, m.encoding, m.step = HEIGHT, WIDTH, "rgb8", WIDTH * 3
        m.data = self.pixels
        self.image.publish(m)
        if self.first_image is None:
            self.first_image = time.monotonic()

    def wait(self, predicate, timeout=DEADLINE_S) -> bool:
        deadline = time.monotonic() + scaled(timeout)
        while time.monotonic() < deadline and not predicate():
            time.sleep(0.01)
        return predicate()

    def close(self):
        self._stop.set()
        self._thread.join()
        self.executor.shutdown()
        self.node.destroy_node()


def is_zero(twist) -> bool:
    return twist.linear.x == 0.0 and twist.angular.z == 0.0


def test_the_controller_drives_a_stand_in_epuck_and_stops_it(ros_context, tmp_path):
    driver = StandInDriver(ros_context)
    log = (tmp_path / "controller.log").open("w+")
    controller = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from tmaze_ros.nodes.controller_node import main; sys.exit(main())",
            "--ros-args",
            "--params-file",
            str(REPO / "config/epuck_real.yaml"),
            "-r",
            "camera/image_raw:=image_raw",
            "-p",
            f"genome_file:={REPO / 'config/example_genome.json'}",
        ],
        env=os.environ,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    try:
        # The camera sends nothing yet: the controller says what it waits for, and sits still.
        assert driver.wait(lambda: "waiting for /image_raw" in Path(log.name).read_text()), Path(
            log.name
        ).read_text()
        assert not driver.commands
        driver.camera_on = True
        assert driver.wait(lambda: any(not is_zero(t) for _, t in driver.commands))
        first = next(at for at, t in driver.commands if not is_zero(t))
        print(f"first command {first - driver.first_image:.3f} s after the first image")

        driver.sensors_on = False
        silent, before = time.monotonic(), len(driver.commands)
        assert driver.wait(lambda: any(is_zero(t) for _, t in driver.commands[before:]))
        stop = next(at for at, t in driver.commands[before:] if is_zero(t))
        print(f"zero command {stop - silent:.3f} s after the driver went silent")
        time.sleep(0.3)
        assert is_zero(driver.commands[-1][1]), "commands went on without inputs"

        driver.sensors_on = True
        assert driver.wait(lambda: not is_zero(driver.commands[-1][1]))
        interrupted = time.monotonic()
        driver.sensors_on = False  # from here on, only the shutdown can send a zero in time
        before = len(driver.commands)
        controller.send_signal(signal.SIGINT)
        assert controller.wait(timeout=scaled(DEADLINE_S)) == 0
        assert driver.wait(lambda: is_zero(driver.commands[-1][1]))
        stop = next(at for at, t in driver.commands[before:] if is_zero(t))
        print(f"zero command {stop - interrupted:.3f} s after SIGINT")
    finally:
        if controller.poll() is None:
            controller.kill()
            controller.wait()
        driver.close()
        log.close()


def test_a_namespaced_controller_from_the_shipped_file_drives_a_namespaced_epuck(
    ros_context, tmp_path
):
    """docs/ros.md's namespaced line: the driver under /epuck, the controller started from the
    shipped file under `__ns:=/epuck`. The file's parameters must reach /epuck/tmaze_controller
    (`ros2 param get /epuck/tmaze_controller lockstep` is false) and the robot must drive."""
    from rclpy.parameter import parameter_value_to_python
    from rclpy.parameter_client import AsyncParameterClient

    driver = StandInDriver(ros_context, namespace="/epuck")
    driver.camera_on = True
    log = (tmp_path / "controller.log").open("w+")
    controller = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from tmaze_ros.nodes.controller_node import main; sys.exit(main())",
            "--ros-args",
            "-r",
            "__ns:=/epuck",
            "--params-file",
            str(REPO / "config/epuck_real.yaml"),
            "-r",
            "camera/image_raw:=image_raw",
            "-p",
            f"genome_file:={REPO / 'config/example_genome.json'}",
        ],
        env=os.environ,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    try:
        client = AsyncParameterClient(driver.node, "/epuck/tmaze_controller")
        assert client.wait_for_services(timeout_sec=scaled(DEADLINE_S)), Path(log.name).read_text()
        future = client.get_parameters(["lockstep", "command_interface"])
        assert driver.wait(future.done)
        values = [parameter_value_to_python(v) for v in future.result().values]
        assert values == [False, "cmd_vel"], Path(log.name).read_text()
        assert driver.wait(lambda: any(not is_zero(t) for _, t in driver.commands)), Path(
            log.name
        ).read_text()
    finally:
        controller.send_signal(signal.SIGINT)
        try:
            controller.wait(timeout=scaled(DEADLINE_S))
        except subprocess.TimeoutExpired:
            controller.kill()
            controller.wait()
        driver.close()
        log.close()


def test_a_real_robot_recording_holds_its_images_and_analyses_as_one_trial(ros_context, tmp_path):
    """robot:=real record:=BAG namespace:=/epuck, node by node as the launch file starts them:
    the recorder takes the controller's camera remap, so the bag holds the driver's images; it
    holds the real robot's frames (the driver's, not the simulator's sensor poses), in which
    every frame a message names is found; and `tmaze analyze` makes the per-trial figures of the one
    trial, saying that it takes the driver's odometry origin for the maze frame."""
    from rosbags.rosbag2 import Reader

    driver = StandInDriver(ros_context, namespace="/epuck")
    driver.camera_on = True
    log = (tmp_path / "nodes.log").open("w+")
    ros = ["--ros-args", "-r", "__ns:=/epuck", "-r", "camera/image_raw:=image_raw"]
    bag = tmp_path / "epuck"
    processes = [
        subprocess.Popen(
            [
                sys.executable,
                "-c",
                "import sys; from tmaze_ros.nodes.recorder_node import main; sys.exit(main())",
                "--output",
                str(bag),
                *ros,
                "-p",
                "sensor_frames:=epuck_ros2",  # as the launch starts it with robot:=real
            ],
            env=os.environ,
            stdout=log,
            stderr=subprocess.STDOUT,
        ),
        subprocess.Popen(
            [
                sys.executable,
                "-c",
                "import sys; from tmaze_ros.nodes.controller_node import main; sys.exit(main())",
                *ros,
                "--params-file",
                str(REPO / "config/epuck_real.yaml"),
                "-p",
                f"genome_file:={REPO / 'config/example_genome.json'}",
            ],
            env=os.environ,
            stdout=log,
            stderr=subprocess.STDOUT,
        ),
    ]
    try:
        moving = lambda: sum(not is_zero(t) for _, t in driver.commands) >= 40  # noqa: E731
        assert driver.wait(moving, timeout=60), Path(log.name).read_text()
    finally:
        for p in reversed(processes):  # the controller first: its zero command is recorded
            p.send_signal(signal.SIGINT)
            try:
                p.wait(timeout=scaled(DEADLINE_S))
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        driver.close()
        log.close()
    with Reader(bag) as reader:
        counts = {c.topic: c.msgcount for c in reader.connections}
    assert counts.get("/epuck/image_raw", 0) > 0, counts
    assert counts.get("/epuck/rnn/activity", 0) > 0 and counts.get("/epuck/odom", 0) > 0, counts
    # the real robot's frames, as its driver sends them (ps0 at -15 deg, not the simulator's
    # -17.2), and every frame the bag's messages name found through them, the images' too
    assert counts.get("/tf_static") == 1 and counts.get("/tf", 0) > 0, counts
    _, named = bag_frames(bag)
    assert {"ps0", "pipuck_image_raw", "odom", "base_link"} <= named
    assert not unreachable(bag), unreachable(bag)
    with Reader(bag) as reader:
        (static,) = [c for c in reader.connections if c.topic == "/tf_static"]
        (_, _, raw), *_ = reader.messages(connections=[static])
    ps0 = next(
        t
        for t in typestore().deserialize_cdr(raw, static.msgtype).transforms
        if t.child_frame_id == "ps0"
    )
    yaw = 2 * math.atan2(ps0.transform.rotation.z, ps0.transform.rotation.w)
    assert math.isclose(math.degrees(yaw), -15.0, abs_tol=1e-9)

    result = subprocess.run(
        [
            sys.executable,
            "-c",
            "import sys; from tmaze_cli.main import main; sys.exit(main())",
            "analyze",
            str(bag),
            "--namespace",
            "/epuck",
            "--out",
            str(tmp_path / "report"),
            "--quiet",
        ],
        capture_output=True,
        text=True,
        timeout=scaled(300),
    )
    assert result.returncode == 0, result.stdout + result.stderr
    assert "per-trial figures only" in result.stderr and "maze's frame" in result.stderr
    figures = sorted(p.name for p in (tmp_path / "report/figures").iterdir())
    assert figures == ["epuck_trial0_activity_heatmaps.png", "epuck_trial0_trajectory.png"]


def test_a_lockstep_controller_on_a_real_robot_says_why_it_does_nothing(ros_context, tmp_path):
    """The parameter file left out (or not reaching the node): a lockstep controller gets the
    driver's readings, which are never stamped together, and must say so instead of sitting
    silent."""
    driver = StandInDriver(ros_context)
    driver.camera_on = True
    log = (tmp_path / "controller.log").open("w+")
    controller = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from tmaze_ros.nodes.controller_node import main; sys.exit(main())",
            "--genome-file",
            str(REPO / "config/example_genome.json"),
            "--ros-args",
            "-r",
            "camera/image_raw:=image_raw",
        ],
        env=os.environ,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    try:
        said = lambda: "never a complete set of one stamp" in Path(log.name).read_text()  # noqa: E731
        assert driver.wait(said), Path(log.name).read_text()
        assert not driver.commands
    finally:
        controller.send_signal(signal.SIGINT)
        try:
            controller.wait(timeout=scaled(DEADLINE_S))
        except subprocess.TimeoutExpired:
            controller.kill()
            controller.wait()
        driver.close()
        log.close()
