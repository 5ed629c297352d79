"""Play a bag back into a live ROS graph, the way `ros2 bag play --clock` would, for users
without rosbag2 (`tmaze replay BAG`).

Every recorded topic but the controller's own (its commands and activity: a live controller is
what the replay is for) is published again as the recorded CDR bytes, at the recorded pace (log
time) scaled by ``rate``, with each topic's QoS as tmaze offers it (the maze and /tf_static
latched); /clock (or the bag's own clock topic, /robot1/clock) is published from the log
times, so nodes on use_sim_time follow the bag's time. A topic whose message type has no
Python package here (tf2_msgs from pip) is skipped.

Before a bag is played, `Player.wait_for_subscribers` waits for discovery (a message published
before its subscriber is matched is lost, and a lockstep controller then waits for ever), and
`reset_controller` resets the bag's controller through its ~/reset: each bag's episode starts
from its first sensor stamp again, which a controller that has answered a later stamp takes for
a start that came late and ignores.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from rosbags.rosbag2 import Reader

from tmaze_contract import topics as tp
from tmaze_contract.topics import TopicSpec
from tmaze_ros.interfaces import ros
from tmaze_ros.nodes.recorder_node import CMD_VEL_TOPIC, RECORDABLE, message_class, qos_profile
from tmaze_sim.errors import UserError

if TYPE_CHECKING:
    from rclpy.node import Node
    from rclpy.publisher import Publisher

# What a live controller publishes itself.
CONTROLLER_TOPICS = frozenset({tp.WHEEL_TOPIC, tp.ACTIVITY_TOPIC, CMD_VEL_TOPIC})
SLEEP_SLICE_S = 0.05  # a stop request is seen within this
DISCOVERY_SETTLE_S = 0.5  # matched subscriptions unchanged this long: discovery is done
CONTROLLER_NODE = "tmaze_controller"


def _spec(topic: str, msgtype: str) -> TopicSpec:
    """The topic's tmaze QoS (by its name without a namespace), else the default."""
    for name, spec in RECORDABLE.items():
        if topic == name or topic.endswith(name):
            return TopicSpec(topic, msgtype, spec.qos)
    return TopicSpec(topic, msgtype)


class Player:
    """The bag's publishers on ``node`` (an rclpy Node), created at once so that discovery can
    match them before `play`. Topics ending in one of ``skip`` are left out, and so are the
    controller's and /clock (`play` makes it from the log times)."""

    def __init__(self, node: Node, bag: str | os.PathLike[str], skip: Iterable[str] = ()) -> None:
        from rosgraph_msgs.msg import Clock

        self.node, self.bag = node, Path(bag)
        left_out = (*CONTROLLER_TOPICS, tp.CLOCK_TOPIC, *skip)
        self.publishers: dict[str, Publisher] = {}
        clock_topic = tp.CLOCK_TOPIC
        with Reader(self.bag) as reader:
            for c in reader.connections:
                if c.topic.endswith(tp.CLOCK_TOPIC):
                    clock_topic = c.topic  # a robot's own (/robot1/clock), where it had one
                if c.topic.endswith(left_out) or c.topic in self.publishers:
                    continue
                try:
                    kind = message_class(c.msgtype)
                except ImportError:
                    node.get_logger().warning(f"{c.topic}: no Python type {c.msgtype}; skipped")
                    continue
                self.publishers[c.topic] = node.create_publisher(
                    kind, c.topic, qos_profile(_spec(c.topic, c.msgtype))
                )
        self._clock = node.create_publisher(
            Clock, clock_topic, qos_profile(tp.TOPICS[tp.CLOCK_TOPIC])
        )

    @property
    def namespace(self) -> str:
        """The namespace the bag was recorded in ("" for none), from its task events or, without
        them, its first range topic."""
        for suffix in (tp.EVENTS_TOPIC, tp.RANGE_TOPICS[0]):
            for topic in self.publishers:
                if topic.endswith(suffix):
                    return topic.removesuffix(suffix)
        return ""

    def wait_for_subscribers(self, timeout: float) -> list[str]:
        """Wait until every subscription the graph knows of on the bag's topics is matched to
        its publisher, and the matches have not changed for DISCOVERY_SETTLE_S (discovery
        matches topic by topic), at most ``timeout`` s; return the topics nobody subscribes to."""
        deadline = time.monotonic() + timeout
        matched: tuple[int, ...] = ()
        since = time.monotonic()
        while True:
            now_matched = tuple(p.get_subscription_count() for p in self.publishers.values())
            known = tuple(self.node.count_subscribers(t) for t in self.publishers)
            if now_matched != matched:
                matched, since = now_matched, time.monotonic()
            done = any(matched) and matched == known
            if (done and time.monotonic() - since >= DISCOVERY_SETTLE_S) or (
                time.monotonic() >= deadline
            ):
                break
            time.sleep(SLEEP_SLICE_S)
        return [t for t, n in zip(self.publishers, matched, strict=True) if not n]

    def wait_for_delivery(self, timeout: float) -> None:
        """Wait (at most ``timeout`` s) until every subscriber has what was published, so that
        what follows (a reset, the next bag) cannot overtake it."""
        from rclpy.duration import Duration

        for publisher in self.publishers.values():
            publisher.wait_for_all_acked(Duration(seconds=timeout))

    def close(self) -> None:
        """Destroy the publishers (the node lives on, for the next bag)."""
        for publisher in (*self.publishers.values(), self._clock):
            self.node.destroy_publisher(publisher)
        self.publishers.clear()

    def play(
        self, rate: float = 1.0, clock: bool = True, stop: threading.Event | None = None
    ) -> dict[str, int]:
        """Publish the messages at ``rate`` x their recorded pace (and /clock, with ``clock``)
        until the bag ends or ``stop`` is set; returns the messages published per topic."""
        from rosgraph_msgs.msg import Clock

        if not rate > 0:
            raise UserError(f"rate must be positive, got {rate}")
        stop = stop or threading.Event()
        counts: dict[str, int] = {}
        with Reader(self.bag) as reader:
            wanted = [c for c in reader.connections if c.topic in self.publishers]
            start_wall, first, last_clock = time.monotonic(), None, None
            for connection, log_time, data in reader.messages(wanted):
                first = log_time if first is None else first
                due = start_wall + (log_time - first) / 1e9 / rate
                while not stop.is_set() and (wait := due - time.monotonic()) > 0:
                    time.sleep(min(wait, SLEEP_SLICE_S))
                if stop.is_set():
                    break
                if clock and log_time != last_clock:
                    message = Clock()
                    message.clock.sec, message.clock.nanosec = divmod(log_time, 10**9)
                    self._clock.publish(message)
                    last_clock = log_time
                self.publishers[connection.topic].publish(bytes(data))
                counts[connection.topic] = counts.get(connection.topic, 0) + 1
        return counts


def reset_controller(node: Node, service: str, timeout: float) -> str | None:
    """Call the std_srvs/Trigger ``service`` (a controller's ~/reset) and wait for its answer;
    None once it answered, else why not."""
    from std_srvs.srv import Trigger

    client = node.create_client(Trigger, service)
    try:
        if not client.wait_for_service(timeout_sec=timeout):
            return f"no service {service}"
        future = client.call_async(Trigger.Request())
        deadline = time.monotonic() + timeout
        while not future.done() and time.monotonic() < deadline:
            time.sleep(SLEEP_SLICE_S / 5)  # the node is spun by another thread
        if not future.done():
            return f"{service} did not answer in {timeout:g} s"
        result = future.result()
        if result is None or not result.success:
            return f"{service} refused: {getattr(result, 'message', '')}"
        return None
    finally:
        node.destroy_client(client)


def replay_bags(
    bags: Sequence[str],
    *,
    rate: float,
    clock: bool,
    skip: Sequence[str],
    wait_s: float,
    delay_s: float,
    controller: str | None,
) -> int:
    """Play ``bags`` one after another into the live graph (`tmaze replay`), resetting the
    ``controller`` node (None: none) through its ~/reset before each; 0 when all are played."""
    import sys

    rclpy = ros().rclpy
    rclpy.init()
    node = rclpy.create_node("tmaze_replay")
    executor = ros().SingleThreadedExecutor()
    executor.add_node(node)
    stop = threading.Event()

    def spin() -> None:  # serves discovery and the latched topics while the replay publishes
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    try:
        time.sleep(delay_s)  # as ros2 bag play's --delay
        for bag in bags:
            player = Player(node, bag, skip=skip)
            unheard = player.wait_for_subscribers(wait_s)
            if len(unheard) == len(player.publishers):
                print(
                    f"{bag}: nothing subscribes to its topics yet; playing anyway", file=sys.stderr
                )
            if controller is not None:
                service = _reset_service(controller, player.namespace)
                problem = reset_controller(node, service, wait_s)
                if problem:
                    print(f"{bag}: controller not reset ({problem})", file=sys.stderr)
            counts = player.play(rate=rate, clock=clock, stop=stop)
            player.wait_for_delivery(wait_s)
            player.close()
            print(f"replayed {sum(counts.values())} messages on {len(counts)} topics from {bag}")
    finally:
        stop.set()
        spinner.join()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0


def _reset_service(controller: str, namespace: str) -> str:
    """The controller's ~/reset: /<namespace>/<node>/reset, or <node>/reset for an absolute
    node name."""
    if controller.startswith("/"):
        return f"{controller.rstrip('/')}/reset"
    return f"{namespace}/{controller}/reset"
