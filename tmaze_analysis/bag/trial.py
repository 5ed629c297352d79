"""A trial as bag messages: the fixed message layouts of the trial topics, and `write_trial_bag`,
which writes one recorded trial with the topics, stamps and log times of the live graph.

Recording convention, which a bag recorded from the live graph must follow to load into the same
arrays. A trial of S control steps (S commands; S is ``steps`` of ``episode_end``) is recorded as
the S steps k = 0 .. S-1. Step k, at simulation time k * 0.064 s (header stamps and log times;
in a demo bag the episode starts at 0, in the live graph at its running sim time), holds the
readings published after k commands (after the reset for
k = 0: /clock, ps0..ps7, imu, camera/image_raw, odom), then the wheel command the controller
answered them with and the 50 activities it computed on the way, both stamped with the readings'
stamp. The readings after the S-th command are not recorded: the episode has ended, so no command
answers them. A live bag may hold them (the simulator publishes readings after every step, the
last included); the reader keeps an episode's first S /odom steps only, so both bags load into
the same arrays, and the live one has one more set of sensor messages per episode.

Events: ``episode_start`` {"step": 0, "seed", "stamp_ns"} comes before step 0's sensors
(``stamp_ns``: step 0's simulation time, 0 in a demo bag; the live clock runs on across episodes).
A task event (``lap_start``, ``reward``, ``route_completed``) has the step of the readings at which
its rule fired: the k-th command produced it and it goes with step k's pose. Events of step S lie
past the last recorded step and are written at S * 0.064 s, before ``episode_end`` {"step": S,
"seed", "fitness", "rewards", "repeats", "reward_visits", "routes_completed", "steps",
"reward_sequence", "reflex_active_fraction"} (the outcome's ``TrialOutcome.to_dict``,
docs/design.md §5.1).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tmaze_analysis.bag.writer import BagWriter
from tmaze_analysis.records import TrialRecord
from tmaze_contract import topics as tp
from tmaze_contract.cdr import Layout, layout, typestore
from tmaze_contract.topics import TOPICS
from tmaze_sim import libm
from tmaze_sim.robot import CAMERA_HEIGHT, CAMERA_WIDTH

if TYPE_CHECKING:
    from rosbags.typesys.store import Msg

_STAMP = {"sec": ("<i4", 1), "nanosec": ("<u4", 1)}


def _header(v: dict[str, np.ndarray], frame_id: str) -> Msg:
    t = typestore().types
    stamp = t["builtin_interfaces/msg/Time"](sec=int(v["sec"][0]), nanosec=int(v["nanosec"][0]))
    return t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


@cache
def _range_layout(frame_id: str) -> Layout:
    def build(v: dict[str, np.ndarray]) -> Msg:
        return typestore().types["sensor_msgs/msg/Range"](
            header=_header(v, frame_id),
            radiation_type=tp.RANGE_RADIATION_TYPE,
            field_of_view=tp.RANGE_FIELD_OF_VIEW,
            min_range=tp.RANGE_MIN,
            max_range=tp.RANGE_MAX,
            range=float(v["range"][0]),
            variance=0.0,
        )

    return layout("sensor_msgs/msg/Range", build, {**_STAMP, "range": ("<f4", 1)})


@cache
def _imu_layout() -> Layout:
    t = typestore().types

    def build(v: dict[str, np.ndarray]) -> Msg:
        unknown = np.zeros(9)
        unknown[0] = -1.0  # covariance[0] = -1: this estimate is not provided
        accel = v["accel"]
        return t["sensor_msgs/msg/Imu"](
            header=_header(v, tp.IMU_FRAME),
            orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
            orientation_covariance=unknown,
            angular_velocity=t["geometry_msgs/msg/Vector3"](x=0.0, y=0.0, z=0.0),
            angular_velocity_covariance=unknown.copy(),
            linear_acceleration=t["geometry_msgs/msg/Vector3"](
                x=float(accel[0]), y=float(accel[1]), z=float(accel[2])
            ),
            linear_acceleration_covariance=np.zeros(9),
        )

    return layout("sensor_msgs/msg/Imu", build, {**_STAMP, "accel": ("<f8", 3)})


@cache
def _image_layout() -> Layout:
    def build(v: dict[str, np.ndarray]) -> Msg:
        return typestore().types["sensor_msgs/msg/Image"](
            header=_header(v, tp.CAMERA_OPTICAL_FRAME),
            height=CAMERA_HEIGHT,
            width=CAMERA_WIDTH,
            encoding=tp.IMAGE_ENCODING,
            is_bigendian=0,
            step=CAMERA_WIDTH,
            data=v["data"],
        )

    size = CAMERA_WIDTH * CAMERA_HEIGHT
    return layout("sensor_msgs/msg/Image", build, {**_STAMP, "data": ("u1", size)})


@cache
def _odom_layout() -> Layout:
    t = typestore().types

    def build(v: dict[str, np.ndarray]) -> Msg:
        xy, zw = v["xy"], v["zw"]
        vec = t["geometry_msgs/msg/Vector3"]
        pose = t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=float(xy[0]), y=float(xy[1]), z=0.0),
            orientation=t["geometry_msgs/msg/Quaternion"](
                x=0.0, y=0.0, z=float(zw[0]), w=float(zw[1])
            ),
        )
        twist = t["geometry_msgs/msg/Twist"](
            linear=vec(x=float(v["v"][0]), y=0.0, z=0.0),
            angular=vec(x=0.0, y=0.0, z=float(v["w"][0])),
        )
        return t["nav_msgs/msg/Odometry"](
            header=_header(v, tp.ODOM_FRAME),
            child_frame_id=tp.BASE_FRAME,
            pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
            twist=t["geometry_msgs/msg/TwistWithCovariance"](twist=twist, covariance=np.zeros(36)),
        )

    fields = {**_STAMP, "xy": ("<f8", 2), "zw": ("<f8", 2), "v": ("<f8", 1), "w": ("<f8", 1)}
    return layout("nav_msgs/msg/Odometry", build, fields)


@cache
def _clock_layout() -> Layout:
    def build(v: dict[str, np.ndarray]) -> Msg:
        t = typestore().types
        stamp = t["builtin_interfaces/msg/Time"](sec=int(v["sec"][0]), nanosec=int(v["nanosec"][0]))
        return t["rosgraph_msgs/msg/Clock"](clock=stamp)

    return layout("rosgraph_msgs/msg/Clock", build, _STAMP)


@cache
def _joint_layout(names: tuple[str, ...], field: str) -> Layout:
    """JointState with the given joint names and one array field (position or velocity) filled."""

    def build(v: dict[str, np.ndarray]) -> Msg:
        arrays = {"position": np.zeros(0), "velocity": np.zeros(0), "effort": np.zeros(0)}
        arrays[field] = v[field]
        return typestore().types["sensor_msgs/msg/JointState"](
            header=_header(v, ""), name=list(names), **arrays
        )

    return layout("sensor_msgs/msg/JointState", build, {**_STAMP, field: ("<f8", len(names))})


def _json_default(value: Any) -> Any:
    """Let events carry numpy scalars and arrays."""
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"event value {value!r} is not JSON serialisable")


def _event_bytes(event: Mapping[str, Any]) -> bytes:
    msg = typestore().types["std_msgs/msg/String"](data=json.dumps(event, default=_json_default))
    return bytes(typestore().serialize_cdr(msg, "std_msgs/msg/String", little_endian=True))


def write_trial_bag(
    path: str | os.PathLike[str], trial: TrialRecord, overwrite: bool = False
) -> Path:
    """Write one trial to a bag with every topic of ``TOPICS`` and the scene (/tf, /tf_static,
    /maze/markers: tmaze_contract.scene), all on the simulation clock.

    Step k's messages carry header stamp and log time ``t0_ns + k * dt``, in the order the live
    graph publishes them: /clock, an ``episode_start`` event of that step, the sensors, /odom, the
    controller's /wheel_velocities and /rnn/activity, then the step's other events. Events past
    the last step follow at their own step's time. Returns the bag directory.
    """
    n = trial.n_steps
    dt_ns = round(trial.dt * 1e9)
    sec, nanosec = np.divmod(trial.t0_ns + dt_ns * np.arange(n, dtype=np.int64), 1_000_000_000)
    stamp = {"sec": sec, "nanosec": nanosec}
    yaw = np.asarray(trial.pose[:, 2], dtype=np.float64)
    zw = np.stack([libm.sin(yaw / 2.0), libm.cos(yaw / 2.0)], axis=1)
    per_topic: dict[str, list[bytes]] = {
        tp.CLOCK_TOPIC: _clock_layout().fill(n, **stamp),
        **{
            topic: _range_layout(frame).fill(n, **stamp, range=trial.ranges[:, i])
            for i, (topic, frame) in enumerate(zip(tp.RANGE_TOPICS, tp.RANGE_FRAMES, strict=True))
        },
        tp.IMU_TOPIC: _imu_layout().fill(n, **stamp, accel=trial.accel),
        tp.CAMERA_TOPIC: _image_layout().fill(n, **stamp, data=trial.images.reshape(n, -1)),
        tp.ODOM_TOPIC: _odom_layout().fill(
            n, **stamp, xy=trial.pose[:, :2], zw=zw, v=trial.twist[:, 0], w=trial.twist[:, 1]
        ),
        tp.WHEEL_TOPIC: _joint_layout(tp.WHEEL_JOINTS, "velocity").fill(
            n, **stamp, velocity=trial.wheel
        ),
        tp.ACTIVITY_TOPIC: _joint_layout(tp.NEURON_NAMES, "position").fill(
            n, **stamp, position=trial.activity
        ),
    }
    before = [tp.CLOCK_TOPIC]
    after = [t for t in TOPICS if t not in (tp.CLOCK_TOPIC, tp.EVENTS_TOPIC)]
    events: dict[int, list[Mapping[str, Any]]] = {}
    for event in trial.events:
        events.setdefault(int(event["step"]), []).append(event)

    def event_items(step: int, starts: bool) -> list[tuple[str, bytes]]:
        return [
            (tp.EVENTS_TOPIC, _event_bytes(e))
            for e in events.get(step, ())
            if (e.get("event") == "episode_start") == starts
        ]

    custom = {
        str(k): json.dumps(v, default=_json_default) for k, v in (trial.metadata or {}).items()
    }
    from tmaze_contract import scene  # it loads the maze: only when a trial is written

    stamps_ns = trial.t0_ns + dt_ns * np.arange(n, dtype=np.int64)
    frames = scene.trial_scene(stamps_ns, trial.pose, trial.seed)
    with BagWriter(path, scene.DEMO_BAG_TOPICS, overwrite=overwrite, custom_data=custom) as bag:
        for k in range(n):
            items = [(t, per_topic[t][k]) for t in before]
            items += event_items(k, starts=True)
            items += [(t, per_topic[t][k]) for t in after]
            items += event_items(k, starts=False)
            items += frames[k]
            bag.write_many(items, trial.t0_ns + k * dt_ns)
        for step in sorted(s for s in events if s >= n):
            items = event_items(step, starts=True) + event_items(step, starts=False)
            bag.write_many(items, trial.t0_ns + step * dt_ns)
    return Path(path)
