"""`recorder_node` (ROS node `tmaze_recorder`): the live graph's topics into a rosbag2 MCAP bag.

Parameters
  topics     string[]; the topics to record: relative names are resolved in the node's
             namespace (``recorder_node --ros-args -r __ns:=/robot1`` records /robot1/odom ...),
             absolute ones kept; the bag holds the resolved names (``tmaze analyze --namespace``
             reads them). Default: everything the simulator and controller publish, relative
             (the ``TOPICS`` table, task/events included, and cmd_vel, declared in the bag even
             when no controller publishes it, since a bag's topics are fixed when it is opened),
             the maze markers, and /clock, /tf and /tf_static (global).
  output     the bag directory to create (required).
  overwrite  false (default): refuse an existing bag, and exit with status 2.
  max_bag_duration  s of log (simulation) time per .mcap file (default 300; 0: one file): a
             longer recording is split, rosbag2's max_bag_duration, so that a killed recorder
             leaves only its last file unfinished (``tmaze bag recover`` finishes that one).

In-process (``tmaze up --record DIR``): ``Recorder(node_or_context, output, topics, overwrite,
max_duration_s)``
subscribes on a given node, or on a `tmaze_recorder` node of its own in a given context, and
``close()`` finishes the bag.

Messages are subscribed raw and written as the serialised CDR bytes that arrive, never decoded
and re-encoded, with each topic's QoS as ``TOPICS`` states it (/clock best-effort, the rest
reliable). The bag's writer flushes every 0.5 s of wall time, so a SIGKILL loses at most about
the last second. SIGINT and SIGTERM finish the file (summary, footer, metadata.yaml) once the
recorder has written what had reached it: it spins on until no message has come for 0.25 s, at
most 2 s (``tmaze_ros.entry.settle``).

Log times are simulation time, chosen so that a lockstep recording has exactly the log times of
a ``tmaze demo`` bag (see ``tmaze_analysis.bag.trial``), whatever order the recorder happens to
receive the topics in:

- a message whose first field is a header or a time (sensors, /odom, /clock, the controller's
  /wheel_velocities and /rnn/activity): that stamp, read from the CDR bytes;
- a /task/events event: the simulation time of its step, i.e. its ``stamp_ns`` if it has one
  (``episode_start``), else the last episode start plus ``step`` control periods;
- anything else (/cmd_vel, an event without a step): the latest simulation time received.

A message whose log time cannot be read (cut short, a negative stamp, an event that is not a
tmaze event: see tmaze_sim.events, a /clock more than an hour from the other topics' stamps:
another /clock publisher's) is dropped with a warning, at most one a second per topic with
a count; a failure of the bag itself (a full disk) still ends the recorder, in one line (exit
status 2), not a traceback.

Nothing is filtered: the readings the live simulator publishes after an episode's last command
are recorded too, and the reader drops them (see ``tmaze_analysis.bag.reader``). The publishers keep
their last ``PUBLISHER_QUEUE_DEPTH`` messages (tmaze_contract.topics) and send a reliable
subscriber again what it missed, so a recorder starved of CPU for a second loses nothing; one
starved for longer than that history loses the older messages, as any subscriber would.
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import os
import sys
from collections.abc import Iterable, Mapping, Sequence
from enum import Enum
from functools import partial
from types import MappingProxyType, TracebackType
from typing import TYPE_CHECKING, Self, TypeVar

from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__String as CdrString

from tmaze_analysis.bag import BagError, BagWriter, typestore
from tmaze_contract import scene
from tmaze_contract import topics as tp
from tmaze_contract.cdr import cdr_stamp_ns, deserialize
from tmaze_contract.topics import TOPICS, TopicSpec
from tmaze_ros.entry import NodeFailureError, node_main
from tmaze_ros.guard import ThrottledLog
from tmaze_ros.params import descriptor
from tmaze_sim.events import count_field, parse_event
from tmaze_sim.robot import CONTROL_PERIOD
from tmaze_sim.scene import ROBOTS

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from rclpy.qos import QoSProfile
    from rclpy.subscription import Subscription

V = TypeVar("V")

NODE_NAME = "tmaze_recorder"
CMD_VEL_TOPIC = "/cmd_vel"
RECORDABLE: Mapping[str, TopicSpec] = MappingProxyType(
    {
        **TOPICS,
        CMD_VEL_TOPIC: TopicSpec(CMD_VEL_TOPIC, "geometry_msgs/msg/Twist"),
        **{spec.name: spec for spec in scene.SCENE_TOPICS},
    }
)
"""Every topic the recorder knows the type and QoS of."""
# Relative, so a recorder in a namespace records that robot's topics; /clock and tf are global.
GLOBAL_TOPICS = frozenset({tp.CLOCK_TOPIC, scene.TF_TOPIC, scene.TF_STATIC_TOPIC})
DEFAULT_TOPICS: tuple[str, ...] = tuple(
    name if name in GLOBAL_TOPICS else name.lstrip("/") for name in RECORDABLE
)
CONTROL_PERIOD_NS = round(CONTROL_PERIOD * 1e9)
SENSOR_FRAMES = (*ROBOTS, "none")
"""Whose /tf_static a bag gets where tf2_msgs is missing (the `sensor_frames` parameter)."""
# Reader-side history per topic: about 3 s of a free-running sim at 20x real time, so a recorder
# that stalls briefly (a chunk being compressed) loses nothing.
SUBSCRIPTION_DEPTH = 1000
_STAMP_TYPES = frozenset({"std_msgs/msg/Header", "builtin_interfaces/msg/Time"})
MAX_BAG_DURATION_S = 300.0
MAX_LOG_TIME_NS = 2**63  # MCAP log times are unsigned 64-bit; keep clear of the top bit
# A /clock this far from the graph's other stamps is not the simulator's (which publishes /clock
# with the stamp of its readings): recorded, it stretched a bag to 2^31 s.
CLOCK_JUMP_NS = 3600 * 10**9


class LogTime(Enum):
    """How a topic's messages get their log time (see the module docstring)."""

    STAMP = "stamp"
    EVENT = "event"
    LATEST = "latest"


def log_time_kind(spec: TopicSpec) -> LogTime:
    """STAMP for types that begin with a header or a time, EVENT for task events, else LATEST."""
    if spec.name == tp.EVENTS_TOPIC:
        return LogTime.EVENT
    _, fields = typestore().fielddefs[spec.msgtype]
    first = fields[0][1][1] if fields else None
    return LogTime.STAMP if first in _STAMP_TYPES else LogTime.LATEST


class SimClock:
    """The simulation-time log time of each received message; ROS-free, fed the CDR bytes."""

    def __init__(self, control_period_ns: int = CONTROL_PERIOD_NS) -> None:
        """Start before any simulation time is known (0)."""
        self.control_period_ns = control_period_ns
        self.latest_ns = 0
        self.episode_start_ns: int | None = None
        self.last_stamp_ns: int | None = None  # of the last stamped message other than /clock

    def log_time(self, kind: LogTime, data: bytes | memoryview, clock: bool = False) -> int:
        """Log time of one message of a topic of this kind; advances the latest time seen.
        ``clock``: a /clock message, refused (ValueError) more than CLOCK_JUMP_NS from the
        last other stamp (another /clock publisher)."""
        if kind is LogTime.STAMP:
            t = cdr_stamp_ns(data)
            if not clock:
                self.last_stamp_ns = t
            elif self.last_stamp_ns is not None and abs(t - self.last_stamp_ns) > CLOCK_JUMP_NS:
                raise ValueError(
                    f"a /clock at {t / 1e9:.0f} s where the graph's readings are at "
                    f"{self.last_stamp_ns / 1e9:.0f} s: another /clock publisher?"
                )
        elif kind is LogTime.EVENT:
            t = self._event_time(data)
        else:
            return self.latest_ns
        self.latest_ns = max(self.latest_ns, t)
        return t

    def _event_time(self, data: bytes | memoryview) -> int:
        """EventError (a ValueError) for a message that is not a tmaze event."""
        try:
            text = deserialize(data, CdrString).data
        except Exception as exc:  # rosbags' SerdeError and the struct errors beneath it
            raise ValueError(f"not a std_msgs/String ({exc})") from None
        event = parse_event(text)
        stamp, step = count_field(event, "stamp_ns"), count_field(event, "step")
        t = None
        if stamp is not None:
            if event.get("event") == "episode_start":
                self.episode_start_ns = stamp
            t = stamp
        elif step is not None and self.episode_start_ns is not None:
            t = self.episode_start_ns + step * self.control_period_ns
        if t is not None and t >= MAX_LOG_TIME_NS:
            raise ValueError(f"time {t} ns beyond what a bag can hold")
        return self.latest_ns if t is None else t


def topic_specs(topics: Iterable[str]) -> list[TopicSpec]:
    """The specs of the named topics, /task/events first (see ``Recorder``); ValueError if one
    is unknown or named twice."""
    names = [t if t.startswith("/") else f"/{t}" for t in topics]
    if unknown := [t for t in names if t not in RECORDABLE]:
        raise ValueError(f"cannot record {unknown}: known topics are {list(RECORDABLE)}")
    if len(set(names)) != len(names):
        raise ValueError(f"topics named twice: {sorted({t for t in names if names.count(t) > 1})}")
    if not names:
        raise ValueError("no topics to record")
    return sorted((RECORDABLE[t] for t in names), key=lambda s: s.name != tp.EVENTS_TOPIC)


def message_class(msgtype: str) -> type:
    package, _, name = msgtype.split("/")
    return getattr(importlib.import_module(f"{package}.msg"), name)


def _has_type(msgtype: str) -> bool:
    """Whether rclpy can have this message type (its Python package is installed)."""
    try:
        message_class(msgtype)
    except ImportError:
        return False
    return True


def qos_profile(spec: TopicSpec) -> QoSProfile:
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=SUBSCRIPTION_DEPTH,
        reliability=ReliabilityPolicy.RELIABLE
        if spec.qos.reliability == "reliable"
        else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.VOLATILE
        if spec.qos.durability == "volatile"
        else DurabilityPolicy.TRANSIENT_LOCAL,
    )


class Recorder:
    """Records topics to a bag from an rclpy node, or from a node of its own in a context.

    Spin ``recorder.node`` (the given node, or the recorder's `tmaze_recorder`) in an executor;
    ``close()`` finishes the bag. The /task/events subscription is created first: when an
    ``episode_start`` and its episode's first readings (same log time) are waiting together,
    the executor serves it first, so the file has the demo bag's order (the reader copes with
    the readings arriving first too).
    """

    def __init__(
        self,
        node_or_context: Node | Context | None,
        output: str | os.PathLike[str],
        topics: Iterable[str] = DEFAULT_TOPICS,
        overwrite: bool = False,
        max_duration_s: float | None = MAX_BAG_DURATION_S,
        sensor_frames: str = "sim",
    ) -> None:
        """Open the bag (BagError if it exists and not ``overwrite``) and subscribe; a new .mcap
        file every ``max_duration_s`` of log time (None: one file). Without tf2_msgs,
        ``sensor_frames`` says whose /tf_static the bag gets with its first /odom (SENSOR_FRAMES:
        the simulator's sensor poses, the epuck_ros2 driver's frames, or none)."""
        if sensor_frames not in SENSOR_FRAMES:
            raise ValueError(
                f"sensor_frames must be one of {', '.join(SENSOR_FRAMES)}, got {sensor_frames!r}"
            )
        self._robot_frames = sensor_frames
        from rclpy.node import Node

        given = list(topics)
        specs = topic_specs(given)
        self.node: Node
        if isinstance(node_or_context, Node):
            self._own_node, self.node = False, node_or_context
        else:
            self._own_node, self.node = True, Node(NODE_NAME, context=node_or_context)
        # Relative names are the node's namespace's, as `ros2 bag record` resolves them; the bag
        # holds the resolved names (/robot1/odom for a recorder in /robot1).
        # Remaps apply too (-r /clock:=clock gives each robot's bag its own clock).
        resolved = {"/" + t.lstrip("/"): self.node.resolve_topic_name(t) for t in given}
        self._names = {spec.name: resolved[spec.name] for spec in specs}
        self.clock = SimClock()
        self.log = ThrottledLog(self.node.get_logger())
        self._closed = False
        self.messages_received = 0
        """Messages taken in so far, written or not (a stopping recorder waits for it to settle)."""
        self._subscriptions: list[Subscription] = []
        try:
            self.bag = BagWriter(
                output,
                [dataclasses.replace(spec, name=self._names[spec.name]) for spec in specs],
                overwrite=overwrite,
                max_duration_s=max_duration_s,
            )
        except BaseException:
            self._release()
            raise
        # Without tf2_msgs (no wheel on the package index) /tf cannot be subscribed: the bag
        # gets it from /odom (odom -> base_link at each pose) and /tf_static with the first
        # /odom: the simulator's sensor poses, as tmaze demo writes them, or a real robot's
        # frames as its driver sends them (prefixed like the odometry's frames).
        names = {spec.name for spec in specs}
        self._derive_tf = scene.TF_TYPE in {s.msgtype for s in specs} and not _has_type(
            scene.TF_TYPE
        )
        self._tf_static_due = (
            self._derive_tf and sensor_frames != "none" and scene.TF_STATIC_TOPIC in names
        )
        self._tf_from_odom = self._derive_tf and {scene.TF_TOPIC, tp.ODOM_TOPIC} <= names
        try:
            for spec in specs:
                if self._derive_tf and spec.msgtype == scene.TF_TYPE:
                    continue
                self._subscriptions.append(
                    self.node.create_subscription(
                        message_class(spec.msgtype),
                        self._names[spec.name],
                        partial(self._on_message, self._names[spec.name], log_time_kind(spec)),
                        qos_profile(spec),
                        raw=True,
                    )
                )
        except BaseException:
            self.close()
            raise
        self.node.get_logger().info(f"recording {len(specs)} topics to {self.bag.path}")

    def __enter__(self) -> Self:
        """Return the recording recorder."""
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        """Close the recorder."""
        self.close()

    @property
    def message_counts(self) -> dict[str, int]:
        """Messages written so far, per topic."""
        return self.bag.message_counts

    def _on_message(self, topic: str, kind: LogTime, data: bytes) -> None:
        self.messages_received += 1
        try:
            log_time = self.clock.log_time(kind, data, clock=topic == tp.CLOCK_TOPIC)
        except Exception as exc:  # bad data: this message is not recorded, the recorder goes on
            self.log.warning(topic, f"{topic}: message not recorded ({exc})")
            return
        try:
            self.bag.write(topic, data, log_time)
            if self._derive_tf and topic == self._names.get(tp.ODOM_TOPIC):
                self._write_tf(data, log_time)
        except (BagError, OSError) as exc:
            if not self._closed:  # a message served while closing is simply not recorded
                raise _cannot_write(self.bag.path, exc) from exc

    def _write_tf(self, odom: bytes, log_time: int) -> None:
        """/tf_static (once) and /tf for one recorded /odom."""
        if self._tf_static_due:
            self._tf_static_due = False
            tf_static = self._names[scene.TF_STATIC_TOPIC]
            prefix = scene.odom_frame_prefix(odom)
            cdr = scene.tf_static_cdr(log_time, prefix, self._robot_frames)
            self.bag.write(tf_static, cdr, log_time)
        if self._tf_from_odom:
            self.bag.write(self._names[scene.TF_TOPIC], scene.odom_tf_cdr_from_odom(odom), log_time)

    def close(self) -> None:
        """Finish the bag, then drop the subscriptions (and the recorder's own node)."""
        if self._closed:
            return
        self._closed = True
        try:
            self.bag.close()
        finally:
            self._release()

    def _release(self) -> None:
        for subscription in self._subscriptions:
            self.node.destroy_subscription(subscription)
        if self._own_node:
            self.node.destroy_node()


def _cannot_write(path: os.PathLike[str], exc: BaseException) -> NodeFailureError:
    """The recorder's one line for a bag it can no longer write (a full disk)."""
    cause: BaseException | None = exc
    while cause is not None and not isinstance(cause, OSError):
        cause = cause.__cause__
    why = f"{cause.strerror or cause}" if isinstance(cause, OSError) else str(exc)
    return NodeFailureError(
        f"recording stopped: cannot write {path} ({why}); what was flushed before stays "
        f"readable, and `tmaze bag recover {path}` finishes it once there is space"
    )


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="recorder_node",
        description="tmaze bag recorder node (ROS 2 node name 'tmaze_recorder'): records the "
        "simulator's and controller's topics to a rosbag2 MCAP bag on the simulation clock.",
        epilog="Everything from --ros-args on goes to ROS, e.g. --ros-args -p output:=run1 "
        "-p overwrite:=true -p \"topics:=['/odom', '/task/events']\"",
    )
    p.add_argument("--output", help="bag directory to create (sets output)")
    p.add_argument("--overwrite", action="store_true", help="replace an existing bag")
    p.add_argument(
        "--max-bag-duration",
        type=float,
        metavar="S",
        help=f"s of sim time per .mcap file (sets max_bag_duration; {MAX_BAG_DURATION_S:.0f} by "
        "default, 0: one file)",
    )
    p.add_argument(
        "--topics",
        nargs="+",
        metavar="TOPIC",
        help=f"sets topics ({len(RECORDABLE)} by default: " + " ".join(DEFAULT_TOPICS) + ")",
    )
    return p


def _declare_read_only(
    node: Node, name: str, default: V, text: str, floats: tuple[float, float] | None = None
) -> V:
    """Declare a start-up parameter, read-only, and return its value (of the default's type:
    rclpy refuses an override of another type)."""
    value = node.declare_parameter(
        name, default, descriptor(text, read_only=True, floats=floats)
    ).value
    if not isinstance(value, type(default)):
        raise ValueError(f"parameter {name} must be a {type(default).__name__}, got {value!r}")
    return value


class RecorderNode:
    """The `tmaze_recorder` node of `recorder_node`: parameters in, a Recorder on its node."""

    def __init__(
        self, parameter_overrides: list[Parameter], context: Context | None = None
    ) -> None:
        from rclpy.node import Node

        self.node = Node(NODE_NAME, context=context, parameter_overrides=parameter_overrides)
        # All read-only: the bag is opened, and its topics fixed, at start-up.
        declare = partial(_declare_read_only, self.node)
        try:
            topics = declare("topics", list(DEFAULT_TOPICS), "topics to record")
            output = str(declare("output", "", "bag directory to create (required)"))
            overwrite = bool(declare("overwrite", False, "replace an existing bag"))
            duration = float(
                declare(
                    "max_bag_duration",
                    MAX_BAG_DURATION_S,
                    "s of sim time per .mcap file (0: one file)",
                    floats=(0.0, 1e9),
                )
            )
            sensor_frames = str(
                declare(
                    "sensor_frames",
                    "sim",
                    "without tf2_msgs, whose /tf_static the bag gets: sim (the simulator's "
                    "sensor poses), epuck_ros2 (a real robot's frames, as its driver sends "
                    "them) or none",
                )
            )
            if not output:
                raise ValueError("no bag directory: set the parameter output (or --output)")
            self.recorder = Recorder(
                self.node, output, topics, overwrite, duration or None, sensor_frames
            )
        except BagError as exc:
            self.node.destroy_node()
            raise ValueError(str(exc)) from exc
        except BaseException:
            self.node.destroy_node()
            raise

    def destroy(self) -> None:
        """Finish the bag (summary and footer), say what it holds, destroy the node."""
        try:
            self.recorder.close()
        except (BagError, OSError) as exc:
            self.node.destroy_node()
            raise _cannot_write(self.recorder.bag.path, exc) from exc
        counts = self.recorder.message_counts
        print(
            f"recorder_node: {sum(counts.values())} messages on "
            f"{sum(1 for c in counts.values() if c)} topics in {self.recorder.bag.path}",
            file=sys.stderr,
        )
        self.node.destroy_node()


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point: parse arguments, start ROS, record until SIGINT or SIGTERM."""
    return node_main(
        "recorder_node",
        _parser(),
        argv,
        lambda a: {
            "output": a.output,
            "overwrite": True if a.overwrite else None,
            "topics": a.topics,
            "max_bag_duration": a.max_bag_duration,
        },
        RecorderNode,
        settle_progress=lambda wrapper: wrapper.recorder.messages_received,
    )


if __name__ == "__main__":
    sys.exit(main())
