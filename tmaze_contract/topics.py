"""The topics a tmaze trial produces: names, ROS types, QoS and message constants.

One table, used by the bag writer and reader, the fast evaluator's demo bags and the live recorder
node, so that a bag from the ROS graph and one from the fast evaluator look the same.

QoS. Every topic is offered ``reliable``, ``volatile``, ``keep_last(10)`` (rclpy's default
profile) except ``/clock``, which uses rclcpp's ``ClockQoS`` (``best_effort``, ``keep_last(1)``,
the profile the ROS time source subscribes with). Sensors are reliable rather than best-effort
(``SensorDataQoS``) because the lockstep loop must not drop a step, and a reliable offer still
matches best-effort subscribers such as Foxglove or ``ros2 topic echo``. Nothing is latched
(transient_local): a late subscriber must not receive an old episode's events as new ones.

In a bag the profile is written the way ``ros2 bag record`` in Jazzy writes what it discovers on
the graph: DDS discovery carries no history or depth, so those are ``unknown`` and ``0``, the
deadline, lifespan and liveliness lease are the RMW's "infinite" (9223372036 s 854775807 ns) and
liveliness is ``automatic``. ``ros2 bag play`` replaces the history with its default anyway.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, Literal

import yaml

from tmaze_controller.genome import N_NEURONS
from tmaze_sim.robot import IR_MAX_RANGE, N_IR
from tmaze_sim.scene import (  # noqa: F401 (re-exported: the messages' frame ids)
    BASE_FRAME,
    CAMERA_FRAME,
    CAMERA_OPTICAL_FRAME,
    IMU_FRAME,
    ODOM_FRAME,
    RANGE_FRAMES,
)

Reliability = Literal["reliable", "best_effort"]
Durability = Literal["volatile", "transient_local"]

# RMW_DURATION_INFINITE as rosbag2 writes it in metadata (rmw_time_t {sec, nsec}).
INFINITE_DURATION: dict[str, int] = {"sec": 9223372036, "nsec": 854775807}


# Publisher-side history of every tmaze topic: a reliable subscriber that the machine starves of
# CPU (a recorder beside other work) is sent again what it missed, up to 2.5 s of lockstep at 400
# steps a second; rclpy's usual 10 was 25 ms, and a starved recorder lost those steps
# (docs/reliability.md). KEEP_LAST: a slow subscriber never holds the publisher back.
PUBLISHER_QUEUE_DEPTH = 1000


@dataclass(frozen=True)
class QosProfile:
    """The QoS a tmaze publisher offers on one topic."""

    reliability: Reliability = "reliable"
    durability: Durability = "volatile"
    depth: int = PUBLISHER_QUEUE_DEPTH

    def rosbag2_profiles(self) -> list[dict[str, Any]]:
        """``offered_qos_profiles`` for metadata.yaml (version 9), as rosbag2 records it."""
        return [
            {
                "history": "unknown",
                "depth": 0,
                "reliability": self.reliability,
                "durability": self.durability,
                "deadline": dict(INFINITE_DURATION),
                "lifespan": dict(INFINITE_DURATION),
                "liveliness": "automatic",
                "liveliness_lease_duration": dict(INFINITE_DURATION),
                "avoid_ros_namespace_conventions": False,
            }
        ]

    def rosbag2_yaml(self) -> str:
        """``offered_qos_profiles`` for MCAP channel metadata: the same list as a YAML string."""
        return yaml.safe_dump(
            self.rosbag2_profiles(), default_flow_style=False, sort_keys=False
        ).rstrip("\n")


DEFAULT_QOS = QosProfile()
CLOCK_QOS = QosProfile(reliability="best_effort", depth=1)
# Requests queued per service of every node (rclpy keeps 10): a burst of 150 asynchronous calls
# at once is answered whole.
SERVICE_QUEUE_DEPTH = 256
# Subscriber-side history of what a lockstep step waits for (readings, their answer, events):
# at 2000 messages a second a flood on the same topic fills 10 in 5 ms, less than a loaded
# machine deschedules a process for, and the message awaited was pushed out.
INPUT_QUEUE_DEPTH = 1000
# Images a quarter as deep: the queue holds what a flood sends, and a flood of 640x480 frames
# 1000 deep would hold 900 MB (the simulator's 10x8 frames are 80 bytes).
IMAGE_QUEUE_DEPTH = INPUT_QUEUE_DEPTH // 4


@dataclass(frozen=True)
class TopicSpec:
    """One topic: fully qualified name, ROS 2 type name, and the QoS it is offered with."""

    name: str
    msgtype: str
    qos: QosProfile = DEFAULT_QOS


def relative(topic: str) -> str:
    """The name a node publishes or subscribes ``topic`` by: relative, so that a node in a
    namespace (``/robot1``) uses that robot's topic. (/clock and tf stay global.)"""
    return topic.removeprefix("/")


RANGE_TOPICS: tuple[str, ...] = tuple(f"/ps{i}" for i in range(N_IR))
IMU_TOPIC = "/imu"
CAMERA_TOPIC = "/camera/image_raw"
ODOM_TOPIC = "/odom"
CLOCK_TOPIC = "/clock"
EVENTS_TOPIC = "/task/events"
WHEEL_TOPIC = "/wheel_velocities"
ACTIVITY_TOPIC = "/rnn/activity"

_SPECS = (
    *(TopicSpec(name, "sensor_msgs/msg/Range") for name in RANGE_TOPICS),
    TopicSpec(IMU_TOPIC, "sensor_msgs/msg/Imu"),
    TopicSpec(CAMERA_TOPIC, "sensor_msgs/msg/Image"),
    TopicSpec(ODOM_TOPIC, "nav_msgs/msg/Odometry"),
    TopicSpec(CLOCK_TOPIC, "rosgraph_msgs/msg/Clock", CLOCK_QOS),
    TopicSpec(EVENTS_TOPIC, "std_msgs/msg/String"),
    TopicSpec(WHEEL_TOPIC, "sensor_msgs/msg/JointState"),
    TopicSpec(ACTIVITY_TOPIC, "sensor_msgs/msg/JointState"),
)

TOPICS: MappingProxyType[str, TopicSpec] = MappingProxyType({s.name: s for s in _SPECS})
"""Every topic of a tmaze trial, by fully qualified name, in the order a step publishes them."""

# Message constants shared by the simulator node and the bag writer; the frame ids are
# tmaze_sim.scene's (imported above).
RANGE_RADIATION_TYPE = 1  # sensor_msgs/Range INFRARED
RANGE_FIELD_OF_VIEW = 0.26  # rad
RANGE_MIN = 0.0  # m
RANGE_MAX = IR_MAX_RANGE  # m
IMAGE_ENCODING = "mono8"
WHEEL_JOINTS: tuple[str, str] = ("left_wheel_joint", "right_wheel_joint")
NEURON_NAMES: tuple[str, ...] = tuple(f"n{i:02d}" for i in range(N_NEURONS))
