"""A robot RViz and Foxglove can draw: the e-puck's URDF (robot_description, latched by sim_node),
the camera's CameraInfo and its REP 103 optical frame, and every frame a message names found in
the bag's tf tree, as an RViz-style consumer looks them up."""

from __future__ import annotations

import math
import os
import signal
import subprocess
import sys
import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from tf_frames import bag_frames, unreachable
from timeouts import scaled

from tmaze_contract import topics as tp
from tmaze_contract.urdf import epuck_urdf, rpy
from tmaze_sim.scene import sensor_transforms

REPO = Path(__file__).resolve().parents[1]


def quaternion(roll: float, pitch: float, yaw: float) -> np.ndarray:
    cr, sr, cp, sp = (
        math.cos(roll / 2),
        math.sin(roll / 2),
        math.cos(pitch / 2),
        math.sin(pitch / 2),
    )
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    return np.array(
        [
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
            cr * cp * cy + sr * sp * sy,
        ]
    )


@pytest.mark.parametrize("prefix", ["", "robot1/"])
def test_the_urdf_has_every_frame_where_tf_static_puts_it(prefix):
    root = ET.fromstring(epuck_urdf(prefix))
    links = {link.get("name") for link in root.iter("link")}
    assert links == {prefix + "base_link", *(prefix + tf.child for tf in sensor_transforms())}
    joints = {j.find("child").get("link"): j for j in root.iter("joint")}
    for tf in sensor_transforms():
        joint = joints[prefix + tf.child]
        assert joint.get("type") == "fixed"
        assert joint.find("parent").get("link") == prefix + tf.parent
        origin = joint.find("origin")
        xyz = [float(v) for v in origin.get("xyz").split()]
        q = quaternion(*(float(v) for v in origin.get("rpy").split()))
        assert np.allclose(xyz, tf.translation, atol=1e-9)
        assert min(abs(q - tf.rotation).max(), abs(q + tf.rotation).max()) < 1e-8, tf.child


def test_the_optical_frame_looks_along_the_cameras_x_axis_with_y_down():
    (optical,) = [tf for tf in sensor_transforms() if tf.child == tp.CAMERA_OPTICAL_FRAME]
    assert optical.parent == tp.CAMERA_FRAME
    x, y, z, w = optical.rotation
    matrix = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    # columns: the optical axes in the camera's frame (z forward, x right, y down)
    assert np.allclose(matrix[:, 2], [1, 0, 0]) and np.allclose(matrix[:, 0], [0, -1, 0])
    assert np.allclose(matrix[:, 1], [0, 0, -1])
    assert np.allclose(rpy(optical.rotation), (-math.pi / 2, 0, -math.pi / 2))


def test_every_frame_a_demo_bag_names_is_in_its_tf_tree(tmp_path):
    from tmaze_analysis.bag import write_trial_bag
    from tmaze_controller.genome import load_genome
    from tmaze_study.demo import run_demo_trials

    genome = load_genome(REPO / "config/example_genome.json")
    demo = run_demo_trials(genome, np.array([3]), 20, nthread=1, progress=False)
    bag = write_trial_bag(tmp_path / "demo", demo.trial(0))
    parents, named = bag_frames(bag)
    assert {tp.CAMERA_OPTICAL_FRAME, "ps0", "imu", "odom", "base_link"} <= named
    assert not unreachable(bag)
    urdf_links = {link.get("name") for link in ET.fromstring(epuck_urdf()).iter("link")}
    assert set(parents) - {"base_link"} <= urdf_links


@pytest.mark.slow
def test_sim_node_publishes_its_robot_description_and_camera_info(ros_context, tmp_path):
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from sensor_msgs.msg import CameraInfo, Image
    from std_msgs.msg import String

    log = (tmp_path / "sim.log").open("w+")
    sim = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from tmaze_ros.nodes.sim_node import main; sys.exit(main())",
        ],
        env=os.environ,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    viewer = rclpy.create_node("viewer", context=ros_context)
    got: dict[str, list] = {"description": [], "info": [], "image": []}
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    viewer.create_subscription(String, "robot_description", got["description"].append, latched)
    viewer.create_subscription(CameraInfo, "camera/camera_info", got["info"].append, 10)
    viewer.create_subscription(Image, "camera/image_raw", got["image"].append, 10)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(viewer)
    try:
        deadline = time.monotonic() + scaled(120)
        while not all(got.values()) and time.monotonic() < deadline:
            ex.spin_once(timeout_sec=0.05)
    finally:
        sim.send_signal(signal.SIGINT)
        sim.wait(timeout=scaled(30))
        ex.shutdown()
        viewer.destroy_node()
        log.close()
    assert all(got.values()), Path(log.name).read_text()
    assert got["description"][0].data == epuck_urdf()
    info, image = got["info"][0], got["image"][0]
    assert info.header.frame_id == image.header.frame_id == tp.CAMERA_OPTICAL_FRAME
    assert (info.width, info.height) == (image.width, image.height)
    fx = info.k[0]
    assert fx == info.k[4] and math.isclose(2 * math.atan(info.width / 2 / fx), 0.84)
    assert (info.k[2], info.k[5]) == (info.width / 2 - 0.5, info.height / 2 - 0.5)


@pytest.mark.slow
@pytest.mark.parametrize(
    ("args", "namespace", "frames", "prefix"),
    [(["--robot", "epuck_ros2"], "/epuck", "epuck_ros2", ""), ([], "/robot1", "sim", "robot1/")],
)
def test_description_node_latches_a_urdf_with_every_frame_the_robot_names(
    ros_context, tmp_path, args, namespace, frames, prefix
):
    """The launch file's robot model without robot_state_publisher, as `ros2 run` starts it: a
    late viewer gets the URDF, and its links are every frame the robot's messages name (a real
    e-puck: the driver's ps0..ps7 and the camera node's pipuck_image_raw)."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.qos import DurabilityPolicy, QoSProfile
    from std_msgs.msg import String

    log = (tmp_path / "description.log").open("w+")
    node = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys; from tmaze_ros.nodes.description_node import main; sys.exit(main())",
            *args,
            "--ros-args",
            "-r",
            f"__ns:={namespace}",
        ],
        env=os.environ,
        stdout=log,
        stderr=subprocess.STDOUT,
    )
    viewer = rclpy.create_node("viewer", context=ros_context)
    got: list = []
    latched = QoSProfile(depth=1, durability=DurabilityPolicy.TRANSIENT_LOCAL)
    viewer.create_subscription(String, f"{namespace}/robot_description", got.append, latched)
    ex = SingleThreadedExecutor(context=ros_context)
    ex.add_node(viewer)
    try:
        deadline = time.monotonic() + scaled(60)
        while not got and time.monotonic() < deadline and node.poll() is None:
            ex.spin_once(timeout_sec=0.05)
    finally:
        node.send_signal(signal.SIGINT)
        node.wait(timeout=scaled(30))
        ex.shutdown()
        viewer.destroy_node()
        log.close()
    assert got, Path(log.name).read_text()
    assert got[0].data == epuck_urdf(prefix, frames)
    links = {link.get("name") for link in ET.fromstring(got[0].data).iter("link")}
    named = {"base_link", *(f"ps{i}" for i in range(8))}
    named |= {"pipuck_image_raw"} if frames == "epuck_ros2" else {"camera_optical", "imu"}
    assert {prefix + f for f in named} <= links
