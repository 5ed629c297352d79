"""rosbag2-compatible MCAP bags (Jazzy, metadata version 9), written and read without ROS.

A bag is a directory ``<name>/`` holding ``<name>_0.mcap`` (profile ``ros2``, ``cdr`` messages,
``ros2msg`` schemas with every dependency's definition appended, rosbag2's channel metadata),
``<name>_1.mcap`` ... when split (``max_duration_s``, rosbag2's max_bag_duration: a file is
finished and the next begun once its messages span that much log time), and ``metadata.yaml``.
rosbags provides the types, CDR serialisation, schema text and type hashes; mcap writes the
files. The writer flushes its open chunk and rewrites metadata.yaml every ``flush_period_s`` of
wall time, so a killed process loses at most that much; the reader reads such a footerless file
up to its last complete chunk, and `recover_bag` (``tmaze bag recover``) rewrites it into a
finished file that every MCAP reader opens.
"""

from __future__ import annotations

import json
import logging
import math
import os
import shutil
import threading
from collections.abc import Callable, Iterable, Iterator, Mapping
from dataclasses import dataclass
from functools import cache
from importlib.metadata import version
from pathlib import Path
from types import TracebackType
from typing import Any, Self

import numpy as np
import yaml
from mcap.reader import NonSeekingReader, make_reader
from mcap.records import Channel, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader
from mcap.writer import CompressionType, Writer
from rosbags.rosbag2 import Reader, ReaderError

from tmaze_analysis.records import TrialArrays, TrialRecord
from tmaze_controller.sensors import CAMERA_HEIGHT, CAMERA_WIDTH, image_to_grey
from tmaze_ros import topics as tp
from tmaze_ros.cdr import Layout, layout, typestore
from tmaze_ros.topics import TOPICS, TopicSpec
from tmaze_sim.events import EventError, count_field, parse_event

_log = logging.getLogger(__name__)

METADATA_FILE = "metadata.yaml"
_METADATA_TMP = "metadata.yaml.tmp"
# The chunk size of rosbag2's MCAP writer (mcap C++ default): bounds memory and what a crash loses.
CHUNK_SIZE = 768 * 1024
FLUSH_PERIOD_S = 0.5
# libyaml when present: metadata.yaml is rewritten every flush, under the writer's lock.
_YAML_DUMPER = getattr(yaml, "CSafeDumper", yaml.SafeDumper)
_LIBRARY = f"tmaze (mcap-python {version('mcap')}, rosbags {version('rosbags')})"

BinIndex = Callable[[np.ndarray], np.ndarray]


class BagError(Exception):
    """A bag that cannot be written or read; the message names the file and what was readable."""


@cache
def _schema(msgtype: str) -> tuple[bytes, str]:
    """ros2msg schema text (the type, then each dependency after a ``MSG:`` rule), RIHS01 hash."""
    text, _ = typestore().generate_msgdef(msgtype, ros_version=2)
    return text.encode(), typestore().hash_rihs01(msgtype)


# --------------------------------------------------------------------------------------- writing


def _prepare_directory(path: Path, overwrite: bool) -> None:
    """Create the bag directory, removing an existing bag only when asked to."""
    if path.exists() or path.is_symlink():
        if not overwrite:
            raise BagError(f"{path} exists; refusing to overwrite it (pass overwrite=True)")
        if not path.is_dir() or path.is_symlink():
            raise BagError(f"{path} exists and is not a bag directory; not removing it")
        # Only ever delete what a bag consists of, never a directory that merely has its name.
        foreign = [
            p.name
            for p in path.iterdir()
            if not (
                p.is_file() and (p.suffix == ".mcap" or p.name in {METADATA_FILE, _METADATA_TMP})
            )
        ]
        if foreign:
            raise BagError(f"{path} is not a bag (it holds {sorted(foreign)[:5]}); not removing it")
        shutil.rmtree(path)
    path.mkdir(parents=True)


def _topic_specs(topics: Iterable[str | TopicSpec]) -> list[TopicSpec]:
    specs = []
    for topic in topics:
        if isinstance(topic, TopicSpec):
            specs.append(topic)
        elif topic in TOPICS:
            specs.append(TOPICS[topic])
        else:
            raise BagError(f"unknown topic {topic!r}: pass a TopicSpec for topics outside TOPICS")
    names = [s.name for s in specs]
    if len(set(names)) != len(names):
        raise BagError(f"topics declared twice: {sorted({n for n in names if names.count(n) > 1})}")
    return specs


@dataclass
class _FileStats:
    """What metadata.yaml says about one .mcap file of a bag."""

    name: str
    start_ns: int | None = None
    end_ns: int = 0
    count: int = 0
    first_ns: int | None = None  # the log time of its first message, where its duration counts

    def note(self, log_time_ns: int, n: int = 1) -> None:
        if self.first_ns is None:
            self.first_ns = log_time_ns
        if self.start_ns is None or log_time_ns < self.start_ns:
            self.start_ns = log_time_ns
        self.end_ns = max(self.end_ns, log_time_ns)
        self.count += n


def bag_information(
    files: list[_FileStats],
    topics: list[dict[str, Any]],
    custom_data: Mapping[str, str] | None,
) -> dict[str, Any]:
    """``rosbag2_bagfile_information`` (version 9), keys in the order rosbag2 writes them.

    ``topics``: one ``{"topic_metadata": {...}, "message_count": n}`` entry per topic."""
    starts = [f.start_ns for f in files if f.count and f.start_ns is not None]
    start = min(starts) if starts else 0
    total = sum(f.count for f in files)
    end = max((f.end_ns for f in files if f.count), default=start)

    def span(f: _FileStats) -> dict[str, Any]:
        first = f.start_ns if f.count and f.start_ns is not None else 0
        return {
            "path": f.name,
            "starting_time": {"nanoseconds_since_epoch": first},
            "duration": {"nanoseconds": f.end_ns - first if f.count else 0},
            "message_count": f.count,
        }

    return {
        "version": 9,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": end - start if total else 0},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": total,
        "topics_with_message_count": topics,
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [f.name for f in files],
        "files": [span(f) for f in files],
        "custom_data": dict(custom_data or {}) or None,
        "ros_distro": "jazzy",
    }


def write_metadata(directory: Path, information: Mapping[str, Any]) -> None:
    """metadata.yaml, written aside and renamed: a crash never leaves half of one."""
    tmp = directory / _METADATA_TMP
    text = yaml.dump(
        {"rosbag2_bagfile_information": dict(information)}, Dumper=_YAML_DUMPER, sort_keys=False
    )
    tmp.write_text(text, encoding="utf-8")
    tmp.replace(directory / METADATA_FILE)


def _finish_mcap(writer: Writer, information: Mapping[str, Any]) -> None:
    # rosbag2's MCAP plugin keeps the bag metadata in the file too (`ros2 bag reindex`).
    serialized = yaml.dump(dict(information), Dumper=_YAML_DUMPER, sort_keys=False)
    writer.add_metadata("rosbag2", {"serialized_metadata": serialized})
    writer.finish()


class BagWriter:
    """Write a rosbag2 MCAP bag, ``<name>_0.mcap`` (then ``_1`` ... if split); use as a context
    manager.

    ``write`` stores already-serialised CDR bytes as they are (what a recorder receives);
    ``write_message`` serialises a rosbags message object first. Messages go into zstd chunks of
    at most about ``chunk_size`` bytes. A background thread flushes the open chunk and rewrites
    metadata.yaml every ``flush_period_s`` seconds of wall time while there is news, so a process
    killed at any moment leaves a bag whose last complete chunk is at most that old.
    ``custom_data`` (str -> str) goes to metadata.yaml as rosbag2's custom_data. With
    ``max_duration_s``, a message whose log time is that far past its file's first one finishes
    the file and goes into the next, so only the last file of a killed recording is unfinished.
    """

    def __init__(
        self,
        path: str | os.PathLike[str],
        topics: Iterable[str | TopicSpec],
        overwrite: bool = False,
        *,
        custom_data: Mapping[str, str] | None = None,
        flush_period_s: float = FLUSH_PERIOD_S,
        chunk_size: int = CHUNK_SIZE,
        max_duration_s: float | None = None,
    ) -> None:
        """Create the bag directory and the first MCAP file, and declare every topic."""
        self.path = Path(path)
        specs = _topic_specs(topics)
        if max_duration_s is not None and not max_duration_s > 0:
            raise BagError(f"max_duration_s must be positive, got {max_duration_s}")
        self._max_duration_ns = None if max_duration_s is None else round(max_duration_s * 1e9)
        self._chunk_size = chunk_size
        self._custom_data = {str(k): str(v) for k, v in (custom_data or {}).items()}
        _prepare_directory(self.path, overwrite)
        self._specs: dict[str, TopicSpec] = {spec.name: spec for spec in specs}
        self._counts: dict[str, int] = dict.fromkeys(self._specs, 0)
        self._files: list[_FileStats] = []
        self._open_file()
        self._lock = threading.Lock()
        self._dirty = False
        self._closed = False
        self._error: BaseException | None = None
        self._write_metadata()
        self._stop = threading.Event()
        self._flusher = threading.Thread(
            target=self._flush_periodically,
            args=(flush_period_s,),
            name=f"bag flush {self.path.name}",
            daemon=True,
        )
        self._flusher.start()

    def __enter__(self) -> Self:
        """Return the open writer."""
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """Close the bag, also after an error: what was written so far stays readable."""
        self.close()

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        with self._lock:
            return dict(self._counts)

    @property
    def files(self) -> list[Path]:
        """The bag's .mcap files so far, the open one last."""
        with self._lock:
            return [self.path / f.name for f in self._files]

    def _open_file(self) -> None:
        """Begin the next .mcap file, declaring every topic in it."""
        stats = _FileStats(f"{self.path.name}_{len(self._files)}.mcap")
        self._stream = (self.path / stats.name).open("xb")
        self._writer = Writer(
            self._stream, chunk_size=self._chunk_size, compression=CompressionType.ZSTD
        )
        self._writer.start(profile="ros2", library=_LIBRARY)
        self._stream.flush()  # the header on disk at once: a file killed now is empty, not cut
        self._channels: dict[str, int] = {}
        schema_ids: dict[str, int] = {}
        for spec in self._specs.values():
            text, type_hash = _schema(spec.msgtype)
            if spec.msgtype not in schema_ids:
                schema_ids[spec.msgtype] = self._writer.register_schema(
                    spec.msgtype, "ros2msg", text
                )
            metadata = {
                "offered_qos_profiles": spec.qos.rosbag2_yaml(),
                "topic_type_hash": type_hash,
            }
            self._channels[spec.name] = self._writer.register_channel(
                spec.name, "cdr", schema_ids[spec.msgtype], metadata
            )
        self._files.append(stats)

    def _finish_file(self) -> None:
        self._writer.flush()
        _finish_mcap(self._writer, self._bag_information())
        self._stream.close()

    def _roll_if_due(self, log_time_ns: int) -> None:
        """Finish the open file and begin the next if this message is ``max_duration_s`` past
        the file's first one (not its earliest: a stray old stamp must not split every message)."""
        first = self._files[-1].first_ns
        if self._max_duration_ns is None or first is None:
            return
        if log_time_ns - first >= self._max_duration_ns:
            self._finish_file()
            self._open_file()
            self._write_metadata()

    def write(
        self,
        topic: str,
        serialized_cdr: bytes | memoryview,
        log_time_ns: int,
        publish_time_ns: int | None = None,
    ) -> None:
        """Append one serialised message; ``log_time_ns`` is the receive (or simulation) time."""
        with self._lock:
            self._check_open()
            if topic not in self._channels:
                raise BagError(
                    f"{self.path}: topic {topic!r} was not declared when opening the bag"
                )
            self._append(topic, serialized_cdr, log_time_ns, publish_time_ns)

    def write_message(
        self, topic: str, msg: object, log_time_ns: int, publish_time_ns: int | None = None
    ) -> None:
        """Serialise a rosbags message object (of the topic's type) to CDR and append it."""
        spec = self._specs.get(topic)
        if spec is None:
            raise BagError(f"{self.path}: topic {topic!r} was not declared when opening the bag")
        data = typestore().serialize_cdr(msg, spec.msgtype, little_endian=True)
        self.write(topic, data, log_time_ns, publish_time_ns)

    def _write_many(self, items: list[tuple[str, bytes]], log_time_ns: int) -> None:
        """Append several messages with one log time under one lock (the trial writer's path)."""
        with self._lock:
            self._check_open()
            if not items:
                return
            self._roll_if_due(log_time_ns)
            add = self._writer.add_message
            for topic, data in items:
                add(self._channels[topic], log_time_ns, data, log_time_ns)
                self._counts[topic] += 1
            self._note_time(log_time_ns, len(items))

    def _append(
        self,
        topic: str,
        data: bytes | memoryview,
        log_time_ns: int,
        publish_time_ns: int | None,
    ) -> None:
        publish = log_time_ns if publish_time_ns is None else publish_time_ns
        self._roll_if_due(log_time_ns)
        self._writer.add_message(self._channels[topic], log_time_ns, data, publish)
        self._counts[topic] += 1
        self._note_time(log_time_ns)

    def _note_time(self, log_time_ns: int, n: int = 1) -> None:
        self._files[-1].note(log_time_ns, n)
        self._dirty = True

    def flush(self) -> None:
        """Write the open chunk and an up-to-date metadata.yaml now."""
        with self._lock:
            self._check_open()
            self._flush_locked()

    def close(self) -> None:
        """Finish the MCAP file (summary, footer, rosbag2 metadata record) and metadata.yaml."""
        with self._lock:
            if self._closed:
                return
            self._closed = True
        self._stop.set()
        self._flusher.join()
        with self._lock:
            self._finish_file()
            self._write_metadata()
        if self._error is not None:
            raise BagError(f"{self.path}: a background flush failed") from self._error

    def _check_open(self) -> None:
        if self._error is not None:
            raise BagError(f"{self.path}: a background flush failed") from self._error
        if self._closed:
            raise BagError(f"{self.path}: the bag is closed")

    def _flush_locked(self) -> None:
        self._writer.flush()
        self._write_metadata()
        self._dirty = False

    def _flush_periodically(self, period_s: float) -> None:
        while not self._stop.wait(period_s):
            with self._lock:
                if not self._dirty or self._closed:
                    continue
                try:
                    self._flush_locked()
                except Exception as exc:  # kept for the writer's next call, which raises it
                    self._error = exc
                    return

    def _bag_information(self) -> dict[str, Any]:
        topics = [
            {
                "topic_metadata": {
                    "name": spec.name,
                    "type": spec.msgtype,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": spec.qos.rosbag2_profiles(),
                    "type_description_hash": _schema(spec.msgtype)[1],
                },
                "message_count": self._counts[spec.name],
            }
            for spec in self._specs.values()
        ]
        return bag_information(self._files, topics, self._custom_data)

    def _write_metadata(self) -> None:
        write_metadata(self.path, self._bag_information())


_STAMP = {"sec": ("<i4", 1), "nanosec": ("<u4", 1)}


def _header(v: dict[str, np.ndarray], frame_id: str) -> object:
    t = typestore().types
    stamp = t["builtin_interfaces/msg/Time"](sec=int(v["sec"][0]), nanosec=int(v["nanosec"][0]))
    return t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)


@cache
def _range_layout(frame_id: str) -> Layout:
    def build(v: dict[str, np.ndarray]) -> object:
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

    def build(v: dict[str, np.ndarray]) -> object:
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
    def build(v: dict[str, np.ndarray]) -> object:
        return typestore().types["sensor_msgs/msg/Image"](
            header=_header(v, tp.CAMERA_FRAME),
            height=tp.IMAGE_HEIGHT,
            width=tp.IMAGE_WIDTH,
            encoding=tp.IMAGE_ENCODING,
            is_bigendian=0,
            step=tp.IMAGE_WIDTH,
            data=v["data"],
        )

    size = tp.IMAGE_WIDTH * tp.IMAGE_HEIGHT
    return layout("sensor_msgs/msg/Image", build, {**_STAMP, "data": ("u1", size)})


@cache
def _odom_layout() -> Layout:
    t = typestore().types

    def build(v: dict[str, np.ndarray]) -> object:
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
    def build(v: dict[str, np.ndarray]) -> object:
        t = typestore().types
        stamp = t["builtin_interfaces/msg/Time"](sec=int(v["sec"][0]), nanosec=int(v["nanosec"][0]))
        return t["rosgraph_msgs/msg/Clock"](clock=stamp)

    return layout("rosgraph_msgs/msg/Clock", build, _STAMP)


@cache
def _joint_layout(names: tuple[str, ...], field: str) -> Layout:
    """JointState with the given joint names and one array field (position or velocity) filled."""

    def build(v: dict[str, np.ndarray]) -> object:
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
    /maze/markers: tmaze_ros.scene), all on the simulation clock.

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
    zw = np.stack([np.sin(yaw / 2.0), np.cos(yaw / 2.0)], axis=1)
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
    from tmaze_ros import scene  # it builds on this module

    stamps_ns = trial.t0_ns + dt_ns * np.arange(n, dtype=np.int64)
    frames = scene.trial_scene(stamps_ns, trial.pose, trial.seed)
    with BagWriter(path, scene.DEMO_BAG_TOPICS, overwrite=overwrite, custom_data=custom) as bag:
        for k in range(n):
            items = [(t, per_topic[t][k]) for t in before]
            items += event_items(k, starts=True)
            items += [(t, per_topic[t][k]) for t in after]
            items += event_items(k, starts=False)
            items += frames[k]
            bag._write_many(items, trial.t0_ns + k * dt_ns)
        for step in sorted(s for s in events if s >= n):
            items = event_items(step, starts=True) + event_items(step, starts=False)
            bag._write_many(items, trial.t0_ns + step * dt_ns)
    return Path(path)


# --------------------------------------------------------------------------------------- reading

# The sensor topics, each read into one row per message: the readings the controller answered,
# from which the analyses rebuild the network's inputs (the image reduced to 10 x 8 grey as the
# controller node reduces it).
_SENSOR_ROWS: dict[str, Callable[[Any], np.ndarray]] = {
    **{topic: (lambda msg: np.array([msg.range], np.float64)) for topic in tp.RANGE_TOPICS},
    tp.IMU_TOPIC: lambda msg: np.array(
        [msg.linear_acceleration.x, msg.linear_acceleration.y, msg.linear_acceleration.z]
    ),
    tp.CAMERA_TOPIC: lambda msg: image_to_grey(
        msg.data, msg.width, msg.height, msg.encoding, msg.step
    ).reshape(-1),
}
# The per-step topics the analysis needs, plus the events that delimit episodes.
_READ_TOPICS = frozenset(
    {tp.ODOM_TOPIC, tp.ACTIVITY_TOPIC, tp.WHEEL_TOPIC, tp.EVENTS_TOPIC, *_SENSOR_ROWS}
)


class _RawMessages:
    """Serialised messages of some topics of one .mcap file, in log-time (file) order.

    rosbags reads an intact file through its index. A file without a summary or footer (a crash)
    or that rosbags otherwise refuses is streamed record by record by mcap instead, up to the end
    of its last complete chunk; ``truncated`` then tells whether the file ended mid-record.
    """

    def __init__(self, file: Path, topics: frozenset[str], empty_ok: bool = False) -> None:
        """``empty_ok``: a file cut before its first chunk holds nothing, not an error (the
        last file of a split bag, begun just before its recorder was killed)."""
        self.file = file
        self.topics = topics
        self.empty_ok = empty_ok
        self.truncated = False

    def __iter__(self) -> Iterator[tuple[str, str, bytes]]:
        """Yield (topic, ROS type name, CDR bytes)."""
        try:
            reader = Reader(self.file)
            reader.open()
        except (ReaderError, OSError) as exc:
            _log.debug("%s: rosbags cannot open it (%s); streaming it instead", self.file, exc)
            yield from self._stream(str(exc))
            return
        count = 0
        try:
            connections = [c for c in reader.connections if c.topic in self.topics]
            if connections:
                for connection, _, data in reader.messages(connections):
                    count += 1
                    yield connection.topic, connection.msgtype, data
        except Exception as exc:  # any failure of the library while decoding the file
            raise BagError(
                f"{self.file}: corrupt; {count} messages of {sorted(self.topics)} read before "
                f"that: {exc}"
            ) from exc
        finally:
            reader.close()

    def _stream(self, why: str) -> Iterator[tuple[str, str, bytes]]:
        total = 0
        with self.file.open("rb") as stream:
            size = os.fstat(stream.fileno()).st_size
            reader = NonSeekingReader(stream, validate_crcs=True)
            try:
                for schema, channel, message in reader.iter_messages(log_time_order=False):
                    total += 1
                    if channel.topic in self.topics:
                        yield channel.topic, schema.name if schema else "", message.data
            except Exception as exc:  # a record cut off by the end of the file, or a corrupt one
                # mcap reports a cut-off record variously (EndOfFile, short struct or chunk);
                # what tells truncation from corruption is that the failing read hit the end.
                if stream.tell() < size:
                    raise BagError(
                        f"{self.file}: corrupt or not MCAP at byte {stream.tell()} of {size} "
                        f"({exc!r}); {total} messages readable before it (rosbags: {why})"
                    ) from exc
                if total == 0 and not self.empty_ok:
                    raise BagError(
                        f"{self.file}: ends before its first complete chunk ({exc!r}); "
                        f"no message readable (rosbags: {why})"
                    ) from exc
                self.truncated = True
                _log.warning(
                    "%s: cut short (%s); read %d messages, up to its last complete chunk",
                    self.file,
                    why,
                    total,
                )


class _Rows:
    """Append-only (stamp, values) table that grows by doubling: no per-message objects kept."""

    def __init__(self) -> None:
        self.stamps = np.empty(0, dtype=np.int64)
        self.values: np.ndarray | None = None
        self.n = 0

    def append(self, stamp: int, values: np.ndarray, what: str) -> None:
        if self.values is None:
            self.values = np.empty((256, len(values)))
            self.stamps = np.empty(256, dtype=np.int64)
        elif len(values) != self.values.shape[1]:
            raise BagError(
                f"{what}: {len(values)} values where earlier messages had {self.values.shape[1]}"
            )
        if self.n == len(self.stamps):
            self.stamps = np.resize(self.stamps, 2 * self.n)
            self.values = np.resize(self.values, (2 * self.n, self.values.shape[1]))
        self.stamps[self.n] = stamp
        self.values[self.n] = values
        self.n += 1

    def take_from(self, stamp: int) -> _Rows:
        """Remove the rows stamped at or after ``stamp`` and return them, in order."""
        taken = _Rows()
        if self.values is None:
            return taken
        mine, values = self.stamps[: self.n], self.values[: self.n]
        late = mine >= stamp
        if late.any():
            taken.stamps, taken.values, taken.n = mine[late], values[late], int(late.sum())
            keep = int(self.n - taken.n)
            self.stamps[:keep], self.values[:keep] = mine[~late], values[~late]
            self.n = keep
        return taken

    def aligned(self, stamps: np.ndarray, width: int) -> np.ndarray:
        """Values at the given sorted stamps; NaN rows where no message has that stamp.

        ``width`` is the row width when no message was read at all.
        """
        if self.values is not None:
            width = self.values.shape[1]
        out = np.full((len(stamps), width), np.nan)
        if self.values is None or not len(stamps):
            return out
        mine = self.stamps[: self.n]
        pos = np.minimum(np.searchsorted(stamps, mine), len(stamps) - 1)
        hit = stamps[pos] == mine
        out[pos[hit]] = self.values[: self.n][hit]
        return out


def _stamp_ns(header: Any) -> int:
    return int(header.stamp.sec) * 1_000_000_000 + int(header.stamp.nanosec)


class _Episode:
    """The messages of one episode, from its episode_start event on."""

    def __init__(self, start: dict[str, Any], source: Path) -> None:
        self.seed = start.get("seed")
        self.events = [start]
        self.source = source
        self.odom = _Rows()
        self.activity = _Rows()
        self.wheel = _Rows()
        self.sensors = {topic: _Rows() for topic in _SENSOR_ROWS}
        self.end: dict[str, Any] | None = None
        self.odom_at_end = 0  # /odom rows read before the episode_end
        self.truncated = False

    @property
    def first_stamp(self) -> int | None:
        return int(self.odom.stamps[0]) if self.odom.n else None

    def claim(self, other: _Episode, stamp: int) -> None:
        """Take over the rows of ``other`` stamped at or after this episode's start."""
        self.odom = other.odom.take_from(stamp)
        self.activity = other.activity.take_from(stamp)
        self.wheel = other.wheel.take_from(stamp)
        self.sensors = {t: rows.take_from(stamp) for t, rows in other.sensors.items()}

    @property
    def steps(self) -> int | None:
        """The number of commands the episode ran, its episode_end's ``steps``, if stated."""
        steps = (self.end or {}).get("steps")
        return (
            steps if isinstance(steps, int) and not isinstance(steps, bool) and steps >= 0 else None
        )

    def step_rows(self) -> tuple[np.ndarray, np.ndarray]:
        """The episode's step stamps (sorted, unique) and each one's first /odom row."""
        steps = self.steps
        n = min(self.odom_at_end, self.odom.n) if self.end and steps is None else self.odom.n
        stamps, first = np.unique(self.odom.stamps[:n], return_index=True)
        if steps is not None:  # the readings after the last command answer no command
            stamps, first = stamps[:steps], first[:steps]
        return stamps, first

    @property
    def surplus(self) -> int:
        """/odom stamps read with the episode that are neither its steps nor the readings after
        its last command."""
        read = len(np.unique(self.odom.stamps[: self.odom.n]))
        return max(0, read - len(self.step_rows()[0]) - (self.steps is not None))

    def result(self, bin_index: BinIndex, metadata: dict[str, Any]) -> TrialArrays:
        stamps, first = self.step_rows()
        odom = self.odom.values[: self.odom.n][first] if self.odom.values is not None else None
        if odom is None:
            odom = np.empty((0, 5))
        pose = odom[:, :3]
        end = self.end or {}
        if "reward_sequence" in end:
            sequence = [int(a) for a in end["reward_sequence"]]
        else:
            sequence = [
                int(e["arm"])
                for e in self.events
                if e.get("event") == "reward" and not e.get("repeat") and "arm" in e
            ]

        def summary(key: str, kind: type) -> Any:
            return kind(end[key]) if end.get(key) is not None else None

        def sensor(topic: str, width: int) -> np.ndarray:
            return self.sensors[topic].aligned(stamps, width)

        return TrialArrays(
            seed=int(self.seed) if self.seed is not None else None,
            time=(stamps - stamps[0]) / 1e9 if len(stamps) else np.empty(0),
            stamp_ns=stamps,
            pose=pose,
            twist=odom[:, 3:5],
            bin=(
                np.asarray(bin_index(pose[:, :2]), dtype=np.int64)
                if len(stamps)
                else np.empty(0, dtype=np.int64)
            ),
            activity=self.activity.aligned(stamps, tp.N_NEURONS),
            wheel=self.wheel.aligned(stamps, 2),
            ranges=np.hstack([sensor(t, 1) for t in tp.RANGE_TOPICS]),
            accel=sensor(tp.IMU_TOPIC, 3),
            grey=sensor(tp.CAMERA_TOPIC, CAMERA_WIDTH * CAMERA_HEIGHT).reshape(
                -1, CAMERA_HEIGHT, CAMERA_WIDTH
            ),
            events=self.events,
            reward_sequence=sequence,
            fitness=summary("fitness", float),
            rewards=summary("rewards", int),
            repeats=summary("repeats", int),
            reward_visits=summary("reward_visits", int),
            routes_completed=summary("routes_completed", int),
            complete=self.end is not None,
            truncated=self.truncated,
            source=str(self.source),
            metadata=metadata,
        )


class _EpisodeSplitter:
    """Cuts a bag's message stream into episodes at ``episode_start`` events.

    /odom defines an episode's steps: from its episode_start up to its episode_end, at most as
    many as the episode_end's ``steps`` (its commands; see ``tmaze_study.demo``). The live
    simulator also publishes the readings after the last command, which no command answers: at
    the end's log time, so they may be recorded just before or just after episode_end; either
    way they are read and then dropped. An episode_start shares its log time with its first
    readings, which a recorder may have received first: an episode_start with a ``stamp_ns``
    takes over the rows read before it that are stamped at or after that time. The controller's
    messages answer a sensor stamp and may arrive after the sim has moved on, so one older than
    the current episode's first step still goes to the previous episode; rows are then matched
    by header stamp. Messages before the first episode_start belong to no episode. An
    episode_start with the stamp and seed of the current episode's is the simulator announcing
    it again to a subscriber that joined late: the same episode goes on. A message that cannot
    be part of a trial (an event that is not one, a command or activity of the wrong size, an
    unreadable image) raises BagError, and the reader skips it.
    """

    def __init__(self) -> None:
        self.episodes: list[_Episode] = []
        self._prologue = _Episode({}, Path())  # rows before the first episode_start

    @property
    def orphans(self) -> int:
        """/odom stamps outside every episode: before the first start, or after an end."""
        before = len(np.unique(self._prologue.odom.stamps[: self._prologue.odom.n]))
        return before + sum(e.surplus for e in self.episodes)

    def reconstruct(self, source: Path) -> bool:
        """Make the messages read before any episode_start one episode, its events those of the
        task's rules replayed over its /odom path (tmaze_sim.offline: what the simulator would
        have announced; the path must be in the maze's frame); whether there was a path. Its
        last /odom row counts as the readings after the last command, as in a recording."""
        from tmaze_sim.offline import replay_task

        rows = self._prologue
        stamps, first = np.unique(rows.odom.stamps[: rows.odom.n], return_index=True)
        if not len(stamps):
            return False
        poses = rows.odom.values[: rows.odom.n][first][:, :3]
        replay = replay_task(poses, seed=None, max_steps=max(len(poses) - 1, 1))
        start = {**replay.events[0], "stamp_ns": int(stamps[0])}
        episode = _Episode(start, source)
        episode.claim(rows, int(stamps[0]))
        episode.events += replay.events[1:]
        episode.end = replay.events[-1]
        episode.odom_at_end = episode.odom.n
        self.episodes.append(episode)
        self._prologue = _Episode({}, Path())
        return True

    def add(self, topic: str, msg: Any, source: Path) -> None:
        current = self.episodes[-1] if self.episodes else self._prologue
        if topic == tp.EVENTS_TOPIC:
            try:
                event = parse_event(msg.data)
            except EventError as exc:
                raise BagError(f"a {topic} message that is not an event: {exc}") from None
            if event.get("event") == "episode_start":
                start = count_field(event, "stamp_ns")
                if self.episodes and start is not None and _same_start(current.events[0], event):
                    return  # announced again to a late subscriber
                episode = _Episode(event, source)
                if start is not None:
                    episode.claim(current, start)
                self.episodes.append(episode)
            elif self.episodes:
                current.events.append(event)
                if event.get("event") == "episode_end" and current.end is None:
                    current.end = event
                    current.odom_at_end = current.odom.n
            return
        stamp = _stamp_ns(msg.header)
        where = f"{source} {topic}"
        if topic == tp.ODOM_TOPIC:
            p = msg.pose.pose
            q = p.orientation
            yaw = math.atan2(2.0 * (q.w * q.z + q.x * q.y), 1.0 - 2.0 * (q.y * q.y + q.z * q.z))
            t = msg.twist.twist
            current.odom.append(
                stamp, np.array([p.position.x, p.position.y, yaw, t.linear.x, t.angular.z]), where
            )
            return
        if topic in _SENSOR_ROWS:  # published with /odom, so split into episodes like it
            current.sensors[topic].append(stamp, _SENSOR_ROWS[topic](msg), where)
            return
        episode = current
        first = current.first_stamp
        if len(self.episodes) > 1 and (first is None or stamp < first):
            episode = self.episodes[-2]
        values, width = (
            (msg.position, tp.N_NEURONS) if topic == tp.ACTIVITY_TOPIC else (msg.velocity, 2)
        )
        if len(values) != width:
            raise BagError(f"{topic} with {len(values)} values, a trial's have {width}")
        (episode.activity if topic == tp.ACTIVITY_TOPIC else episode.wheel).append(
            stamp, values, where
        )


def _same_start(a: Mapping[str, Any], b: Mapping[str, Any]) -> bool:
    return a.get("stamp_ns") == b.get("stamp_ns") and a.get("seed") == b.get("seed")


def _not_a_trial(episode: _Episode) -> str | None:
    """Why an episode read from a bag is not a trial, or None if it is one."""
    start, first = count_field(episode.events[0], "stamp_ns"), episode.first_stamp
    if first is None:
        return "no /odom message after its episode_start"
    if start is not None and first > start:
        return (
            f"its readings begin {first - start} ns after its episode_start: the recording "
            "began after the episode did"
        )
    return None


def _maze_bin_index(xy: np.ndarray) -> np.ndarray:
    # Imported on first use: reading a bag needs the maze only for its bins.
    from tmaze_sim.maze import DEFAULT_MAZE

    return DEFAULT_MAZE.bin_index(xy)


def _decode_custom_data(custom: Mapping[str, Any] | None) -> dict[str, Any]:
    """custom_data values are strings; tmaze writes JSON, other tools may not."""
    decoded: dict[str, Any] = {}
    for key, value in (custom or {}).items():
        try:
            decoded[str(key)] = json.loads(value)
        except (TypeError, json.JSONDecodeError):
            decoded[str(key)] = value
    return decoded


def _bag_files(path: Path) -> tuple[list[Path], dict[str, Any]]:
    """The .mcap files of a bag (directory or single file) in order, and its custom_data."""
    if path.is_file():
        return [path], {}
    if not path.is_dir():
        raise BagError(f"{path}: no such bag")
    listed: list[Path] = []
    custom: dict[str, Any] = {}
    meta = path / METADATA_FILE
    if meta.exists():
        try:
            info = yaml.safe_load(meta.read_text(encoding="utf-8"))["rosbag2_bagfile_information"]
            listed = [path / Path(p).name for p in info["relative_file_paths"]]
            custom = _decode_custom_data(info.get("custom_data"))
        except (yaml.YAMLError, KeyError, TypeError, UnicodeDecodeError) as exc:
            _log.warning("%s: unreadable (%s); reading the .mcap files beside it", meta, exc)
        if missing := [p.name for p in listed if not p.exists()]:
            raise BagError(f"{path}: {METADATA_FILE} lists missing files {missing}")
    extra = [p for p in sorted(path.glob("*.mcap")) if p not in listed]
    files = listed + extra
    if not files:
        raise BagError(f"{path}: no .mcap file in this bag directory")
    return files, custom


def read_bag(
    path: str | os.PathLike[str], *, bin_index: BinIndex | None = None, namespace: str = ""
) -> list[TrialArrays]:
    """Read the episodes of one bag (a rosbag2 directory or a single .mcap file).

    ``bin_index`` maps (T, 2) positions to analysis bins; the default is
    ``tmaze_sim.maze.DEFAULT_MAZE.bin_index``. Memory stays proportional to the episodes' arrays:
    only /odom, the sensors, /rnn/activity, /wheel_velocities and /task/events are decoded, one
    at a time. ``namespace`` (e.g. ``/robot1``): read the topics under it (``/robot1/odom``...),
    as a recorder in that namespace records them. A bag without task events (a real robot's, or
    one that did not record them) is read as one episode whose events are the task's rules
    replayed over its /odom path (`_EpisodeSplitter.reconstruct`).
    """
    path = Path(path)
    files, custom = _bag_files(path)
    ts = typestore()
    splitter = _EpisodeSplitter()
    skipped: list[str] = []
    prefix = "/" + namespace.strip("/") if namespace.strip("/") else ""
    wanted = frozenset(prefix + t for t in _READ_TOPICS)
    for file in files:
        messages = _RawMessages(file, wanted, empty_ok=len(files) > 1 and file == files[-1])
        for topic, msgtype, data in messages:
            topic = topic[len(prefix) :]
            expected = TOPICS[topic].msgtype
            if msgtype != expected:
                raise BagError(f"{file}: {topic} has type {msgtype!r}, expected {expected!r}")
            try:
                msg = ts.deserialize_cdr(data, msgtype)
            except Exception as exc:  # rosbags' SerdeError and the struct errors beneath it
                raise BagError(f"{file}: undecodable {topic} message: {exc}") from exc
            try:
                splitter.add(topic, msg, file)
            except (BagError, ValueError) as exc:  # one bad message, not a bad bag
                skipped.append(str(exc))
        if messages.truncated and splitter.episodes:
            splitter.episodes[-1].truncated = True
    if not splitter.episodes and splitter.reconstruct(files[0]):
        _log.warning(
            "%s: no task events: one episode, its laps, rewards and routes reconstructed from "
            "/odom with the task's rules",
            path,
        )
    if skipped:
        _log.warning(
            "%s: skipped %d messages that cannot be part of a trial (the first: %s)",
            path,
            len(skipped),
            skipped[0],
        )
    if splitter.orphans:
        _log.warning(
            "%s: %d /odom messages lie outside every episode (no episode_start before them: the "
            "recording began mid-episode, or after an episode_end); they are not read",
            path,
            splitter.orphans,
        )
    bins = bin_index if bin_index is not None else _maze_bin_index
    trials = []
    for episode in splitter.episodes:
        why = _not_a_trial(episode)
        if why is None:
            try:
                trials.append(episode.result(bins, custom))
                continue
            except (TypeError, ValueError) as exc:  # fields of its episode_end that are no numbers
                why = f"its episode_end cannot be read ({exc})"
        _log.warning("%s: the episode starting %s is not a trial: %s", path, episode.events[0], why)
    return trials


def _is_bag(path: Path) -> bool:
    if path.is_file():
        return path.suffix == ".mcap"
    return path.is_dir() and ((path / METADATA_FILE).exists() or any(path.glob("*.mcap")))


def read_bags(
    paths_or_dirs: str | os.PathLike[str] | Iterable[str | os.PathLike[str]],
    *,
    bin_index: BinIndex | None = None,
    namespace: str = "",
) -> list[TrialArrays]:
    """Read the episodes of several bags; a directory that is not a bag contributes each of its
    subdirectories that is one (holding metadata.yaml or a .mcap file), in name order; the
    topics under ``namespace`` (see `read_bag`)."""
    if isinstance(paths_or_dirs, str | os.PathLike):
        paths_or_dirs = [paths_or_dirs]
    trials: list[TrialArrays] = []
    for path in map(Path, paths_or_dirs):
        if _is_bag(path):
            bags = [path]
        elif path.is_dir():
            bags = [d for d in sorted(path.iterdir()) if d.is_dir() and _is_bag(d)]
            if not bags:
                raise BagError(f"{path}: neither a bag nor a directory of bags")
        else:
            raise BagError(f"{path}: no such bag")
        for bag in bags:
            trials.extend(read_bag(bag, bin_index=bin_index, namespace=namespace))
    return trials


# ------------------------------------------------------------------------------------ recovering


@dataclass(frozen=True)
class FileRecovery:
    """What `recover_bag` did to one .mcap file."""

    file: Path
    recovered: bool  # False: it was finished already and is kept as it is
    messages: int
    lost_bytes: int  # the unfinished record at the end (part of a chunk), dropped


def _summary(file: Path) -> Any:
    """The file's summary if it ends in one and a footer (then every MCAP reader opens it)."""
    try:
        with file.open("rb") as stream:
            return make_reader(stream).get_summary()
    except Exception:  # the end magic, footer or summary missing or cut: not finished
        return None


def _whole_records(file: Path) -> tuple[Header, list[Schema | Channel | Message | Metadata], int]:
    """The file's header, its records up to its last whole chunk, and the bytes they span."""
    header, records, good = None, [], 0
    with file.open("rb") as stream:
        size = os.fstat(stream.fileno()).st_size
        try:
            for record in StreamReader(stream, validate_crcs=True).records:
                if isinstance(record, Header):
                    header = record
                elif isinstance(record, Schema | Channel | Message | Metadata):
                    records.append(record)
                good = stream.tell()
        except Exception as exc:  # a record cut off by the end of the file, or a corrupt one
            # What tells truncation from corruption is that the failing read hit the end.
            if stream.tell() < size:
                raise BagError(
                    f"{file}: corrupt at byte {good} of {size}, not unfinished: {exc}"
                ) from exc
    if header is None:
        raise BagError(f"{file}: not an MCAP file, or cut before the end of its header")
    return header, records, good


_MCAP_MAGIC = b"\x89MCAP0\r\n"


def _cut_before_its_header(file: Path) -> bool:
    """A file begun just before a kill: shorter than the magic and header record, and what it
    holds of them is theirs (no message can be in it)."""
    with file.open("rb") as stream:
        start = stream.read(len(_MCAP_MAGIC))
        try:
            whole = next(iter(StreamReader(stream, skip_magic=True).records), None)
        except Exception:  # cut inside the header record
            whole = None
    return _MCAP_MAGIC.startswith(start) and not isinstance(whole, Header)


class _Rewrite:
    """A finished copy of an unfinished file's whole records, beside it until renamed over it."""

    def __init__(self, file: Path, stats: _FileStats) -> None:
        header, records, good = _whole_records(file)
        self.file, self.lost_bytes = file, file.stat().st_size - good
        self.tmp = file.with_name(f".{file.name}.recovering")
        self.stream = self.tmp.open("wb")
        self.writer = Writer(self.stream, chunk_size=CHUNK_SIZE, compression=CompressionType.ZSTD)
        self.writer.start(profile=header.profile, library=header.library)
        self.channels: dict[int, tuple[str, str, dict[str, str], int]] = {}
        schemas: dict[int, tuple[int, str]] = {}
        ids: dict[int, int] = {}
        for r in records:
            if isinstance(r, Schema) and r.id not in schemas:
                schemas[r.id] = (self.writer.register_schema(r.name, r.encoding, r.data), r.name)
            elif isinstance(r, Channel) and r.id not in ids:
                schema_id, type_name = schemas.get(r.schema_id, (0, ""))
                ids[r.id] = self.writer.register_channel(
                    r.topic, r.message_encoding, schema_id, dict(r.metadata)
                )
                self.channels[r.id] = (r.topic, type_name, dict(r.metadata), 0)
            elif isinstance(r, Message) and r.channel_id in ids:
                self.writer.add_message(
                    ids[r.channel_id], r.log_time, r.data, r.publish_time, r.sequence
                )
                topic, type_name, metadata, n = self.channels[r.channel_id]
                self.channels[r.channel_id] = (topic, type_name, metadata, n + 1)
                stats.note(r.log_time)
            elif isinstance(r, Metadata):
                self.writer.add_metadata(r.name, dict(r.metadata))

    def commit(self, information: Mapping[str, Any]) -> None:
        _finish_mcap(self.writer, information)
        self.stream.flush()
        os.fsync(self.stream.fileno())
        self.stream.close()
        self.tmp.replace(self.file)


def recover_bag(path: str | os.PathLike[str]) -> list[FileRecovery]:
    """Rewrite every unfinished .mcap file of a bag (a recorder killed mid-file) into a finished
    one that rosbags, mcap and Foxglove open, keeping every whole chunk, and metadata.yaml to
    match; finished files are kept as they are, and a file cut before the end of its header
    (begun just before the kill: nothing in it) is deleted. Returns one entry per file."""
    path = Path(path)
    files = [path] if path.is_file() else _bag_files(path)[0]
    results: list[FileRecovery] = []
    for file in [f for f in files if _cut_before_its_header(f)]:
        results.append(FileRecovery(file, True, 0, file.stat().st_size))
        file.unlink()  # nothing to keep; no reader would open it
        files.remove(file)
    stats = [_FileStats(f.name) for f in files]
    topics = _TopicTable()
    rewrites: list[_Rewrite] = []
    for file, stat in zip(files, stats, strict=True):
        summary = _summary(file)
        if summary is None:
            rewrite = _Rewrite(file, stat)
            for topic, type_name, metadata, n in rewrite.channels.values():
                topics.add(topic, type_name, metadata, n)
            rewrites.append(rewrite)
            results.append(FileRecovery(file, True, stat.count, rewrite.lost_bytes))
            continue
        counts = summary.statistics.channel_message_counts
        for channel_id, channel in summary.channels.items():
            schema = summary.schemas.get(channel.schema_id)
            type_name = schema.name if schema else ""
            topics.add(channel.topic, type_name, channel.metadata, counts.get(channel_id, 0))
        st = summary.statistics
        stat.count, stat.start_ns, stat.end_ns = (
            st.message_count,
            st.message_start_time,
            st.message_end_time,
        )
        results.append(FileRecovery(file, False, stat.count, 0))
    information = bag_information(stats, topics.entries(), _raw_custom_data(path))
    for rewrite in rewrites:
        rewrite.commit(information)
    if path.is_dir():
        write_metadata(path, information)
    return results


def _raw_custom_data(path: Path) -> Mapping[str, str] | None:
    """The custom_data of a bag's metadata.yaml as written (strings), if it can be read."""
    try:
        info = yaml.safe_load((path / METADATA_FILE).read_text(encoding="utf-8"))
        return info["rosbag2_bagfile_information"].get("custom_data")
    except (OSError, yaml.YAMLError, KeyError, TypeError, AttributeError, UnicodeDecodeError):
        return None


class _TopicTable:
    """The topics of a bag's files for metadata.yaml: QoS and type hash from their channels."""

    def __init__(self) -> None:
        self._meta: dict[str, dict[str, Any]] = {}
        self._counts: dict[str, int] = {}

    def add(self, topic: str, type_name: str, metadata: Mapping[str, str], n: int) -> None:
        self._counts[topic] = self._counts.get(topic, 0) + n
        if topic in self._meta:
            return
        try:
            qos = yaml.safe_load(metadata.get("offered_qos_profiles", "")) or []
        except yaml.YAMLError:
            qos = []
        self._meta[topic] = {
            "name": topic,
            "type": type_name,
            "serialization_format": "cdr",
            "offered_qos_profiles": qos,
            "type_description_hash": metadata.get("topic_type_hash", ""),
        }

    def entries(self) -> list[dict[str, Any]]:
        return [
            {"topic_metadata": m, "message_count": self._counts[t]} for t, m in self._meta.items()
        ]
