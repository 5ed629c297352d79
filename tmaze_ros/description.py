"""The e-puck's robot model, published as robot_state_publisher would for its fixed joints: the
URDF (tmaze_contract.urdf) latched on `robot_description`, and, where tf2_msgs can be imported
(a ROS 2 install; it has no wheel on the package index), base_link -> every sensor frame on a
latched /tf_static. Both as CDR built from the message definitions (tmaze_contract.scene), the
bytes a bag holds.

`sim_node` publishes it for the simulator's sensor poses unless told not to; `description_node`
publishes it alone, for the simulator or for a real robot's epuck_ros2 frames (the launch file
starts it where robot_state_publisher is not installed).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from tmaze_contract import scene
from tmaze_contract.urdf import epuck_urdf

from .interfaces import ros

if TYPE_CHECKING:
    from rclpy.node import Node
    from rclpy.publisher import Publisher

ROBOT_DESCRIPTION_TOPIC = "robot_description"


def publish_robot_model(node: Node, robot: str, prefix: str) -> list[Publisher]:
    """Latch the URDF of ``robot`` (tmaze_sim.scene.ROBOTS) on `robot_description` (relative,
    as robot_state_publisher's) and, with tf2_msgs, its sensor frames on /tf_static, every frame
    after ``prefix``; the publishers, which must live as long as the node."""
    r = ros()
    latched = r.QoSProfile(depth=scene.LATCHED.depth, durability=r.DurabilityPolicy.TRANSIENT_LOCAL)
    description = node.create_publisher(r.String, ROBOT_DESCRIPTION_TOPIC, latched)
    description.publish(r.String(data=epuck_urdf(prefix, robot)))
    if r.TFMessage is None:
        return [description]
    tf_static = node.create_publisher(r.TFMessage, scene.TF_STATIC_TOPIC, latched)
    tf_static.publish(scene.tf_static_cdr(0, prefix, robot))
    return [description, tf_static]
