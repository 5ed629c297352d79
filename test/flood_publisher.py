"""A hostile publisher for test_flood.py: floods one topic at RATE messages a second until killed.

    python test/flood_publisher.py TOPIC RATE

Every message is well formed and answers nothing: readings and wheel commands stamped one hour
past anything the simulator has sent, cmd_vel (which a lockstep simulator ignores), a task event
of no episode, and a /clock of another graph. It prints "flooding" once its publisher matches a
subscriber, and on SIGINT how many it sent and over how long.
"""

from __future__ import annotations

import signal
import sys
import time

import rclpy
from geometry_msgs.msg import Twist
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Image, Imu, JointState, Range
from std_msgs.msg import String

from tmaze_contract.env import apply_defaults

STRAY_SEC = 3600  # an hour past the simulator's clock: no reading of its has this stamp
BATCH_S = 0.005  # messages are sent in batches this far apart


def message(topic: str, k: int) -> object:
    """The k-th flood message of ``topic``."""
    sec, nanosec = STRAY_SEC + k // 1000, (k % 1000) * 1_000_000
    if topic.startswith("ps"):
        m = Range(range=0.02)
    elif topic == "imu":
        m = Imu()
    elif topic == "camera/image_raw":
        m = Image(height=8, width=10, encoding="mono8", step=10, data=bytes(80))
    elif topic == "wheel_velocities":
        m = JointState(name=["left_wheel_joint", "right_wheel_joint"], velocity=[1.0, 1.0])
    elif topic == "cmd_vel":
        return Twist()
    elif topic == "task/events":
        return String(data='{"event": "reward", "step": 1}')
    elif topic == "/clock":
        m = Clock()
        m.clock.sec, m.clock.nanosec = sec, nanosec
        return m
    else:
        raise SystemExit(f"flood_publisher: no flood for {topic}")
    m.header.stamp.sec, m.header.stamp.nanosec = sec, nanosec
    return m


def main() -> int:
    topic, rate = sys.argv[1], float(sys.argv[2])
    apply_defaults()
    rclpy.init()
    node = rclpy.create_node("flood")
    kind = type(message(topic, 0))
    if topic == "/clock":
        qos = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    else:
        qos = QoSProfile(depth=1000)
    pub = node.create_publisher(kind, topic, qos)
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(True))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(True))
    while not stop and pub.get_subscription_count() == 0:
        time.sleep(0.01)
    print("flooding", flush=True)
    sent, began = 0, time.monotonic()
    while not stop:
        due = int((time.monotonic() - began) * rate)
        while sent < due:
            pub.publish(message(topic, sent))
            sent += 1
        time.sleep(BATCH_S)
    took = time.monotonic() - began
    print(f"sent {sent} in {took:.2f} s: {sent / max(took, 1e-9):.0f} Hz", flush=True)
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
