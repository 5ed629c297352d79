"""The scene topics: /tf, /tf_static and /maze/markers (tmaze_sim.scene), serialised to CDR from
the message definitions (rosbags), so every bag gets them and a live node can publish them raw.

tf2_msgs has no Python wheel on the package index, so a pip-installed graph cannot create a
/tf publisher; bags get /tf and /tf_static all the same (the demo writer from the trial's poses,
the recorder from each /odom it records), and the live maze markers are in the odom frame, which
needs no transform. On a ROS 2 install (tf2_msgs present) sim_node publishes both live.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import cache
from typing import TYPE_CHECKING

import numpy as np
from rosbags.typesys.stores.ros2_jazzy import nav_msgs__msg__Odometry as Odometry

from tmaze_contract.cdr import Layout, deserialize, layout, typestore
from tmaze_contract.topics import TOPICS, QosProfile, TopicSpec
from tmaze_sim import libm
from tmaze_sim.maze import DEFAULT_MAZE
from tmaze_sim.offline import replay_task
from tmaze_sim.scene import (
    BASE_FRAME,
    ODOM_FRAME,
    MarkerSpec,
    Transform,
    maze_markers,
    odom_transform,
    robot_transforms,
)

if TYPE_CHECKING:
    from rosbags.typesys.store import Msg

TF_TOPIC = "/tf"
TF_STATIC_TOPIC = "/tf_static"
MARKERS_TOPIC = "/maze/markers"
TF_TYPE = "tf2_msgs/msg/TFMessage"
MARKERS_TYPE = "visualization_msgs/msg/MarkerArray"
# tf2_ros's QoS: /tf reliable, depth 100; /tf_static and the maze latched (transient_local).
TF_QOS = QosProfile(depth=100)
LATCHED = QosProfile(durability="transient_local", depth=1)
SCENE_TOPICS = (
    TopicSpec(TF_TOPIC, TF_TYPE, TF_QOS),
    TopicSpec(TF_STATIC_TOPIC, TF_TYPE, LATCHED),
    TopicSpec(MARKERS_TOPIC, MARKERS_TYPE, LATCHED),
)
DEMO_BAG_TOPICS: tuple[TopicSpec, ...] = (*TOPICS.values(), *SCENE_TOPICS)
"""Every topic of a tmaze demo bag."""


def _time(stamp_ns: int) -> Msg:
    sec, nanosec = divmod(int(stamp_ns), 10**9)
    return typestore().types["builtin_interfaces/msg/Time"](sec=sec, nanosec=nanosec)


def _header(stamp_ns: int, frame_id: str) -> Msg:
    return typestore().types["std_msgs/msg/Header"](stamp=_time(stamp_ns), frame_id=frame_id)


def _cdr(msg: Msg, msgtype: str) -> bytes:
    return bytes(typestore().serialize_cdr(msg, msgtype, little_endian=True))


def _transform(tf: Transform, stamp_ns: int) -> Msg:
    t = typestore().types
    return t["geometry_msgs/msg/TransformStamped"](
        header=_header(stamp_ns, tf.parent),
        child_frame_id=tf.child,
        transform=t["geometry_msgs/msg/Transform"](
            translation=t["geometry_msgs/msg/Vector3"](*tf.translation),
            rotation=t["geometry_msgs/msg/Quaternion"](*tf.rotation),
        ),
    )


def tf_cdr(transforms: Sequence[Transform], stamp_ns: int) -> bytes:
    """A TFMessage of these transforms, all stamped stamp_ns."""
    msg = typestore().types[TF_TYPE](transforms=[_transform(tf, stamp_ns) for tf in transforms])
    return _cdr(msg, TF_TYPE)


def frame_prefix(namespace: str) -> str:
    """The tf prefix of a robot's frames in ``namespace``: "robot1/" in /robot1, none in /, so
    that robots sharing /tf each have frames of their own (robot_state_publisher's
    frame_prefix)."""
    name = namespace.strip("/")
    return f"{name}/" if name else ""


def prefixed(transforms: Sequence[Transform], prefix: str) -> list[Transform]:
    """The transforms with ``prefix`` before every frame id."""
    return [
        Transform(prefix + tf.parent, prefix + tf.child, tf.translation, tf.rotation)
        for tf in transforms
    ]


def tf_static_cdr(stamp_ns: int, prefix: str = "", robot: str = "sim") -> bytes:
    """/tf_static: base_link -> every sensor of ``robot`` (tmaze_sim.scene.ROBOTS: the
    simulator's poses, or the epuck_ros2 driver's frames), their frames after ``prefix``."""
    return tf_cdr(prefixed(robot_transforms(robot), prefix), stamp_ns)


@cache
def _odom_tf_layout(prefix: str = "") -> Layout:
    def build(v: dict[str, np.ndarray]) -> Msg:
        (x, y), (z, w) = v["xy"].tolist(), v["zw"].tolist()
        stamp = int(v["sec"][0]) * 10**9 + int(v["nanosec"][0])
        (tf,) = prefixed([odom_transform(x, y, 0.0)], prefix)
        return typestore().types[TF_TYPE](
            transforms=[
                _transform(Transform(tf.parent, tf.child, tf.translation, (0, 0, z, w)), stamp)
            ]
        )

    fields = {"sec": ("<i4", 1), "nanosec": ("<u4", 1), "xy": ("<f8", 2), "zw": ("<f8", 2)}
    return layout(TF_TYPE, build, fields)


def odom_tf_cdr(stamps_ns: np.ndarray, poses: np.ndarray, prefix: str = "") -> list[bytes]:
    """/tf for each of T poses (x, y, yaw): odom -> base_link (after ``prefix``), stamped like
    the step."""
    stamps = np.asarray(stamps_ns, np.int64)
    sec, nanosec = np.divmod(stamps, 10**9)
    yaw = np.asarray(poses, np.float64)[:, 2]
    zw = np.stack([libm.sin(yaw / 2.0), libm.cos(yaw / 2.0)], axis=1)
    return _odom_tf_layout(prefix).fill(
        len(stamps), sec=sec, nanosec=nanosec, xy=np.asarray(poses)[:, :2], zw=zw
    )


def odom_tf_cdr_from_odom(odom: bytes) -> bytes:
    """/tf for one serialised nav_msgs/Odometry: its frame -> its child frame (odom ->
    base_link, prefixed as the odometry names them) at its pose and stamp."""
    msg = deserialize(odom, Odometry)
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
    parent, child = msg.header.frame_id or ODOM_FRAME, msg.child_frame_id or BASE_FRAME
    tf = Transform(parent, child, (p.x, p.y, p.z), (q.x, q.y, q.z, q.w))
    return tf_cdr([tf], stamp)


def odom_frame_prefix(odom: bytes) -> str:
    """The prefix of a serialised nav_msgs/Odometry's child frame ("robot1/" of
    "robot1/base_link")."""
    child = deserialize(odom, Odometry).child_frame_id
    return child.removesuffix(BASE_FRAME) if child.endswith(BASE_FRAME) else ""


def markers_cdr(markers: Sequence[MarkerSpec], stamp_ns: int, frame_id: str) -> bytes:
    """A MarkerArray of these markers (action ADD, forever, in frame_id)."""
    t = typestore().types
    header = _header(stamp_ns, frame_id)
    zero = t["builtin_interfaces/msg/Duration"](sec=0, nanosec=0)
    no_texture = t["sensor_msgs/msg/CompressedImage"](
        header=_header(0, ""), format="", data=np.zeros(0, np.uint8)
    )
    no_mesh = t["visualization_msgs/msg/MeshFile"](filename="", data=np.zeros(0, np.uint8))
    out = [
        t["visualization_msgs/msg/Marker"](
            header=header,
            ns=m.ns,
            id=m.id,
            type=m.type,
            action=0,  # ADD (and replace)
            pose=t["geometry_msgs/msg/Pose"](
                position=t["geometry_msgs/msg/Point"](*m.position),
                orientation=t["geometry_msgs/msg/Quaternion"](0.0, 0.0, 0.0, 1.0),
            ),
            scale=t["geometry_msgs/msg/Vector3"](*m.scale),
            color=t["std_msgs/msg/ColorRGBA"](*m.color),
            lifetime=zero,
            frame_locked=False,
            points=[],
            colors=[],
            texture_resource="",
            texture=no_texture,
            uv_coordinates=[],
            text=m.text,
            mesh_resource="",
            mesh_file=no_mesh,
            mesh_use_embedded_materials=False,
        )
        for m in markers
    ]
    return _cdr(t[MARKERS_TYPE](markers=out), MARKERS_TYPE)


def trial_scene(
    stamps_ns: np.ndarray, poses: np.ndarray, seed: int
) -> list[list[tuple[str, bytes]]]:
    """Per step of a trial (poses (T, 3)), the scene messages to write with it: /tf every step;
    at step 0 /tf_static and the maze; the maze again whenever a door opens or closes (the
    doors' states from the task's rules replayed over the path, tmaze_sim.offline)."""
    items = [[(TF_TOPIC, cdr)] for cdr in odom_tf_cdr(stamps_ns, poses)]
    if not items:
        return items
    doors = replay_task(poses, seed, max_steps=max(len(poses) - 1, 1)).door_closed
    items[0] += [(TF_STATIC_TOPIC, tf_static_cdr(int(stamps_ns[0])))]
    for k in range(len(doors)):
        if k == 0 or (doors[k] != doors[k - 1]).any():
            markers = maze_markers(DEFAULT_MAZE, doors[k])
            items[k].append((MARKERS_TOPIC, markers_cdr(markers, int(stamps_ns[k]), ODOM_FRAME)))
    return items
