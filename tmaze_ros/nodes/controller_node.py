"""Controller node `tmaze_controller`: a thin ROS 2 adapter over tmaze_controller.controller.

Subscribes ps0..ps7 (sensor_msgs/Range), imu (sensor_msgs/Imu), camera/image_raw
(sensor_msgs/Image) and task/events (std_msgs/String, JSON); publishes wheel_velocities
(sensor_msgs/JointState) or cmd_vel (geometry_msgs/Twist), and rnn/activity (sensor_msgs/JointState,
position = the 50 activities, stamped with the sensor stamp they answer). Service ~/reset
(std_srvs/Trigger) zeroes the network state, as does every "episode_start" task event.

Parameters
  genome            double[7150]; hot-swappable, validated (a bad one is refused, the old one kept)
  genome_file       path to a .npy or .json genome; hot-swappable likewise. At start-up `genome`
                    is applied after `genome_file`; afterwards the last one set wins; an empty
                    value changes nothing. Loading a genome zeroes the state (an old network's
                    activity means nothing to a new one); the genes already in use are no new
                    genome. `genome` always shows the genes in use (a genome_file brings its
                    genes into it), or an empty array before any: rclpy's GetParameters answers
                    nothing for a request that names a parameter without a value.
  lockstep          (read-only) true: compute once per complete sensor set (8 ranges, imu, image
                    with one header.stamp), as the simulator's lockstep mode expects; false: a timer
                    every 64 ms computes from the latest reading of each sensor, whatever its rate
                    (a real robot: the driver's camera sends 10 frames a second, its other sensors
                    one set every 64 ms), skipping ticks without any new reading; until every
                    input has been heard it logs which it waits for (once, then every 5 s).
  command_interface (read-only) wheel_velocities | cmd_vel
  input_timeout     (s, default 0.5) free-running: once any input is older than this, a zero
                    command (once) until the inputs come back; the epuck_ros2 driver has no
                    watchdog of its own. A zero command is also sent when the node shuts down
                    (SIGINT, SIGTERM), except in lockstep on wheel_velocities.
  wheel_radius, wheel_distance  (m, defaults 0.02, 0.05685: the driver's) for cmd_vel:
                    linear.x = r (wl + wr) / 2, angular.z = r (wr - wl) / L
  ablation, ablation_seed       the ablations of docs/design.md §6.6; shuffles are seeded from
                    (ablation_seed, the episode's trial seed) exactly as in the fast evaluator.
  task, task_set    (read-only) the task (a preset of tmaze_sim.task_config.TASK_PRESETS,
                    default paper) and KNOB=VALUE overrides on it, as sim_node takes them: the
                    reflex is the task's (docs/design.md §5.2, §6.4).
Without a genome the node publishes nothing and warns once.

In lockstep the last answers are kept: readings the simulator sends again (because our answer
was lost, e.g. pushed out of its queue by a flood) get the same command again, not a new step.
No callback ends the node on bad data: whatever one raises is logged (at most once a second per
kind, with a count) and the message dropped; task events are parsed by tmaze_sim.events.

rclpy is imported only once `main` has applied the tmaze ROS environment defaults.
"""

from __future__ import annotations

import argparse
from collections import OrderedDict
from dataclasses import dataclass, field
from functools import cache, partial
from typing import TYPE_CHECKING

import numpy as np

from tmaze_contract import topics as T  # noqa: N812
from tmaze_controller import kernels
from tmaze_controller.ablation import Ablation, parse_ablation
from tmaze_controller.controller import (
    WHEEL_DISTANCE,
    WHEEL_RADIUS,
    Controller,
    twist_from_wheel_speeds,
)
from tmaze_controller.genome import GENOME_LENGTH, LAYOUT_TEXT, load_genome, validate_genome
from tmaze_controller.sensors import (
    CAMERA_HEIGHT,
    CAMERA_WIDTH,
    N_ACCEL,
    N_IR,
    accelerometer_input,
    camera_input,
    image_to_grey,
    proximity_input,
)
from tmaze_ros import interfaces
from tmaze_ros.entry import node_main
from tmaze_ros.guard import ThrottledLog, guarded
from tmaze_ros.namesakes import watch_namesakes
from tmaze_ros.params import declare_task, descriptor, task_of
from tmaze_sim.events import EventError, count_field, parse_event
from tmaze_sim.jit_cache import compiling
from tmaze_sim.robot import CONTROL_PERIOD

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

    from builtin_interfaces.msg import Time
    from rcl_interfaces.msg import SetParametersResult
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import Image, Imu, Range
    from std_msgs.msg import String
    from std_srvs.srv import Trigger

NODE_NAME = "tmaze_controller"
COMMAND_INTERFACES = ("wheel_velocities", "cmd_vel")
QUEUE_DEPTH = T.DEFAULT_QOS.depth
# Partial sensor sets kept while waiting for the rest of a stamp; older ones were lost messages.
# When full, the set stamped farthest from the last readings answered goes (the simulator's
# next readings are one control period later, or the same ones again): a flood of stray
# readings cannot push out the set the loop waits for.
MAX_PENDING_SETS = 8
# Answers kept by stamp: a duplicate cannot trigger a second step, a re-sent set gets the answer.
ANSWERED_MEMORY = 16
INPUT_TIMEOUT_S = 0.5  # diff_drive_controller's cmd_vel timeout
WAITING_LOG_PERIOD_S = 5.0  # "waiting for ..." again at most this often
STOP_ACK_TIMEOUT_S = 1.0  # how long shutting down waits for the zero command to be received
# The inputs a step needs, by the relative names it subscribes them by (the camera's short).
RANGE_SOURCES = tuple(T.relative(t) for t in T.RANGE_TOPICS)
SOURCES = (*RANGE_SOURCES, T.relative(T.IMU_TOPIC), "camera")


@dataclass
class SensorSet:
    """Preprocessed readings of one stamp (lockstep) or the latest of each (free-running)."""

    distances: list[float | None] = field(default_factory=lambda: [None] * N_IR)
    acceleration: np.ndarray | None = None
    grey: np.ndarray | None = None
    stamps: dict[str, tuple[int, int]] = field(default_factory=dict)

    def complete(self) -> bool:
        """Whether every sensor has contributed a reading."""
        return (
            self.acceleration is not None
            and self.grey is not None
            and all(d is not None for d in self.distances)
        )

    def inputs(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Network inputs (1, 8), (1, 3), (1, 80) for the controller."""
        return (
            proximity_input(np.array(self.distances, dtype=np.float64))[None],
            accelerometer_input(self.acceleration)[None],
            camera_input(self.grey)[None],
        )


# What compiling them takes on a first start, idle to loaded 2-core machine (3.6 s loaded here).
FIRST_COMPILE_S = (2, 20)
# The compiled kernels a control step calls (the warm-up compiles them on a first start).
STEP_KERNELS = (
    kernels.avoidance,
    kernels.network_output,
    kernels.recurrent_update,
    kernels.wheel_command,
)


@cache
def _warm_up() -> None:
    """Run one throwaway step, once per process, before any reading arrives: the compiled
    kernels load on their first call (0.5 s here), which would otherwise stall the first
    callback, and free-running the readings queued behind it would look older than
    input_timeout."""
    readings = SensorSet([0.0] * N_IR, np.zeros(N_ACCEL), np.zeros((CAMERA_HEIGHT, CAMERA_WIDTH)))
    Controller(np.zeros(GENOME_LENGTH)).step(*readings.inputs())


def _stamp_key(stamp: Time) -> tuple[int, int]:
    """(sec, nanosec) of a builtin_interfaces/Time, orderable and hashable."""
    return (int(stamp.sec), int(stamp.nanosec))


def _event_fields(data: object) -> tuple[object, int | None, int | None]:
    """The "event", integer "seed" and "stamp_ns" of a JSON task event (None where absent);
    EventError for a message that is not an event."""
    event = parse_event(data)
    return event.get("event"), count_field(event, "seed"), count_field(event, "stamp_ns")


class ControllerNode:
    """The `tmaze_controller` node; `.node` is the rclpy Node to add to an executor."""

    def __init__(
        self,
        *,
        context: Context | None = None,
        parameter_overrides: Sequence[Parameter] | None = None,
        node_name: str = NODE_NAME,
    ) -> None:
        """Create the node, declare and apply its parameters, and wire topics and services."""
        ros = interfaces.ros()
        self.node = ros.Node(
            node_name,
            context=context,
            parameter_overrides=None if parameter_overrides is None else list(parameter_overrides),
        )
        self._controller: Controller | None = None
        self._genome: np.ndarray | None = None
        self._ablation = Ablation.NONE
        self._ablation_seed = 0
        self._trial_seed = 0
        self._wheel_radius = WHEEL_RADIUS
        self._wheel_distance = WHEEL_DISTANCE
        self._warned_no_genome = False
        self._pending: OrderedDict[tuple[int, int], SensorSet] = OrderedDict()
        # stamp -> the wheel speeds that answered it (lockstep)
        self._answers: OrderedDict[tuple[int, int], np.ndarray] = OrderedDict()
        self._latest = SensorSet()
        self._fresh = False
        self._received_ns: dict[str, int] = {}  # free-running: node-clock time of each input
        self._stopped = False  # free-running: a zero command was sent for stale inputs
        self._last_stamp_ns: int | None = None  # stamp of the last readings answered
        self._episode_stamp_ns: int | None = None  # stamp_ns of the episode_start reset for
        self.log = ThrottledLog(self.node.get_logger())
        self._waiting_log = ThrottledLog(self.node.get_logger(), WAITING_LOG_PERIOD_S)
        watch_namesakes(self.node)  # a second controller would answer the readings too
        # Loading a genome builds the network and calls kernels too: the notice comes first.
        with compiling(self.node.get_logger(), *STEP_KERNELS, expected_s=FIRST_COMPILE_S):
            try:
                self._declare_parameters()
            except Exception:
                self.node.destroy_node()  # a refused start-up parameter must not leak a node
                raise
            self._create_interfaces()
            _warm_up()
        if self._controller is None:
            self._warn_no_genome()

    def _declare_parameters(self) -> None:
        """Declare every parameter; start-up values pass the same callback as later changes."""
        ros = interfaces.ros()
        declare_task(self.node, read_only=True)  # before the genome, whose network it shapes
        self.task = task_of(self.node)
        self.node.add_on_set_parameters_callback(self._on_set_parameters)
        declare = self.node.declare_parameter
        self.lockstep = bool(
            declare(
                "lockstep",
                True,
                descriptor(
                    "true: one step per complete sensor set of one stamp (the simulator's "
                    "lockstep); false: a 64 ms timer steps on the latest readings (a real robot)",
                    read_only=True,
                ),
            ).value
        )
        self.command_interface = str(
            declare(
                "command_interface",
                COMMAND_INTERFACES[0],
                descriptor(f"one of {', '.join(COMMAND_INTERFACES)}", read_only=True),
            ).value
        )
        length = (1e-3, 1.0)  # m: a wheel or an axle
        for name, default, text in (
            ("wheel_radius", WHEEL_RADIUS, "m, converts wheel speeds to cmd_vel"),
            ("wheel_distance", WHEEL_DISTANCE, "m, converts wheel speeds to cmd_vel"),
        ):
            declare(name, default, descriptor(text, floats=length))
        declare(
            "input_timeout",
            INPUT_TIMEOUT_S,
            descriptor(
                "s: free-running, a zero command once any input is older than this",
                floats=(0.01, 3600.0),
            ),
        )
        declare(
            "ablation",
            Ablation.NONE.value,
            descriptor(f"one of {', '.join(a.value for a in Ablation)}"),
        )
        declare(
            "ablation_seed",
            0,
            descriptor("seeds the ablation shuffles with each trial seed", integers=(0, 2**63 - 1)),
        )
        declare("genome_file", "", descriptor("a .npy or .json genome to load (empty: none)"))
        # Declared after genome_file, so a start-up `genome` wins over a start-up file.
        declare(
            "genome",
            ros.Parameter.Type.DOUBLE_ARRAY,
            descriptor(f"{GENOME_LENGTH} genes: {LAYOUT_TEXT} (empty: none)"),
        )
        # rclpy's GetParameters answers nothing at all when one of the names asked for has no
        # value (ros2 param dump prints an empty node), so `genome` always holds one: the genes
        # in use, whichever parameter brought them, or an empty array.
        genes = [] if self._genome is None else self._genome.tolist()
        current = self.node.get_parameter_or("genome").value
        if current is None or list(current) != genes:
            self.node.set_parameters(
                [ros.Parameter("genome", ros.Parameter.Type.DOUBLE_ARRAY, genes)]
            )
        self.node.add_pre_set_parameters_callback(self._mirror_genome_file)

    def _create_interfaces(self) -> None:
        """Publishers, subscriptions, the reset service and (free-running) the control timer."""
        ros = interfaces.ros()
        if self.command_interface == "cmd_vel":
            self._command_publisher = self.node.create_publisher(ros.Twist, "cmd_vel", QUEUE_DEPTH)
        else:
            self._command_publisher = self.node.create_publisher(
                ros.JointState, T.relative(T.WHEEL_TOPIC), QUEUE_DEPTH
            )
        self._activity_publisher = self.node.create_publisher(
            ros.JointState, T.relative(T.ACTIVITY_TOPIC), QUEUE_DEPTH
        )
        # Events first: when an episode start and its first sensors are ready together, the
        # executor serves the earlier-created subscription first and resets before stepping.
        guard = partial(guarded, self.log)
        self.node.create_subscription(
            ros.String,
            T.relative(T.EVENTS_TOPIC),
            guard("task/events", self._on_event),
            T.INPUT_QUEUE_DEPTH,
        )
        # Free-running, only the latest reading of each sensor counts (a 640x480 frame queued
        # behind newer ones is stale); lockstep must not drop one, even while a flood of 2000 a
        # second on the same topic comes in faster than a loaded machine serves it.
        depth = T.INPUT_QUEUE_DEPTH if self.lockstep else 1
        subscriptions = [
            self.node.create_subscription(
                ros.Range, topic, guard(topic, partial(self._on_range, index)), depth
            )
            for index, topic in enumerate(RANGE_SOURCES)
        ]
        subscriptions.append(
            self.node.create_subscription(
                ros.Imu, T.relative(T.IMU_TOPIC), guard("imu", self._on_imu), depth
            )
        )
        camera = T.relative(T.CAMERA_TOPIC)
        subscriptions.append(
            self.node.create_subscription(
                ros.Image,
                camera,
                guard(camera, self._on_image),
                T.IMAGE_QUEUE_DEPTH if self.lockstep else 1,
            )
        )
        # The names as resolved (namespace, remaps), for the log.
        self._topic_names = {
            s: sub.topic_name for s, sub in zip(SOURCES, subscriptions, strict=True)
        }
        self.node.create_service(
            ros.Trigger,
            "~/reset",
            guard("reset", self._on_reset),
            qos_profile=ros.QoSProfile(depth=T.SERVICE_QUEUE_DEPTH),
        )
        if not self.lockstep:
            self.node.create_timer(CONTROL_PERIOD, guard("step", self._on_timer))

    @property
    def controller(self) -> Controller | None:
        """The core controller in use (None until a genome is set)."""
        return self._controller

    def destroy(self) -> None:
        """Stop the robot (a zero command, waited for until received), then destroy the node.

        epuck_ros2's driver keeps the last cmd_vel for ever, so leaving without a zero would
        leave a real robot driving; in lockstep on wheel_velocities the simulator only steps
        on answers to its readings, so there is nothing to stop."""
        if self.command_interface == "cmd_vel" or not self.lockstep:
            self._publish_stop()
            self._command_publisher.wait_for_all_acked(
                interfaces.ros().Duration(seconds=STOP_ACK_TIMEOUT_S)
            )
        self.node.destroy_node()

    def _publish_stop(self) -> None:
        """A zero command, stamped now."""
        self._publish_command(np.zeros(2), self.node.get_clock().now().to_msg())

    # --- parameters ----------------------------------------------------------------------------

    def _mirror_genome_file(self, parameters: list[Parameter]) -> list[Parameter]:
        """A new genome_file sets `genome` to its genes in the same request, so that the
        `genome` parameter always shows the genes in use; a file that cannot be read is left to
        `_on_set_parameters` to refuse."""
        names = {p.name for p in parameters}
        file = next((p.value for p in parameters if p.name == "genome_file"), None)
        if not file or "genome" in names:
            return parameters
        try:
            genes = load_genome(file).tolist()
        except Exception:  # refused, with its reason, by _on_set_parameters
            return parameters
        ros = interfaces.ros()
        return [*parameters, ros.Parameter("genome", ros.Parameter.Type.DOUBLE_ARRAY, genes)]

    def _on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Validate every parameter of one request; apply all of them or none."""
        genome, ablation, seed = self._genome, self._ablation, self._ablation_seed
        radius, distance = self._wheel_radius, self._wheel_distance
        try:
            for parameter in parameters:
                name, value = parameter.name, parameter.value
                if name == "genome" and value is not None and len(value) > 0:
                    candidate = validate_genome(value)
                    # the genes already in use, mirrored into `genome`, are no new genome
                    if genome is None or not np.array_equal(candidate, genome):
                        genome = candidate
                elif name == "genome_file" and value:
                    genome = load_genome(value)
                elif name == "ablation":
                    ablation = parse_ablation(value)
                elif name == "ablation_seed":
                    seed = int(value)
                elif name == "wheel_radius":
                    radius = float(value)
                elif name == "wheel_distance":
                    distance = float(value)
                elif name == "command_interface" and value not in COMMAND_INTERFACES:
                    raise ValueError(f"command_interface must be one of {COMMAND_INTERFACES}")
        except Exception as error:  # GenomeError, ValueError, an unreadable file: refused
            self.node.get_logger().error(f"parameter refused: {error}")
            return interfaces.ros().SetParametersResult(successful=False, reason=str(error))
        rebuild = (
            genome is not self._genome or ablation != self._ablation or seed != self._ablation_seed
        )
        self._genome, self._ablation, self._ablation_seed = genome, ablation, seed
        self._wheel_radius, self._wheel_distance = radius, distance
        if rebuild and genome is not None:
            self._controller = Controller(
                genome,
                ablation=ablation,
                ablation_seed=seed,
                trial_seeds=[self._trial_seed],
                task=self.task,
            )
            self._warned_no_genome = False
            self.node.get_logger().info(
                f"controller ready (ablation {ablation.value}, ablation_seed {seed}); state zeroed"
            )
        return interfaces.ros().SetParametersResult(successful=True)

    # --- resets --------------------------------------------------------------------------------

    def reset(self, trial_seed: int | None = None) -> None:
        """Zero the network state, forget buffered readings; optionally take a new trial seed."""
        if trial_seed is not None:
            self._trial_seed = trial_seed
        if self._controller is not None:
            self._controller.reset([self._trial_seed])
        self._pending.clear()
        self._answers.clear()  # a new episode may restart the clock and reuse old stamps
        self._latest = SensorSet()
        self._received_ns.clear()
        self._fresh = False

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        """~/reset service: zero the state, and forget the stamps answered: the episode that
        follows may start from an earlier stamp (a replayed bag, a restarted simulator), and its
        episode_start, with its trial seed, must not be taken for a late one."""
        self.reset()
        self._last_stamp_ns = self._episode_stamp_ns = None
        response.success = True
        response.message = "controller state zeroed"
        return response

    def _on_event(self, msg: String) -> None:
        """task/events: reset on episode_start, taking its trial seed for the ablation shuffles.

        Events and readings travel on different topics; an episode_start that arrives after the
        episode's first readings were answered is ignored (resetting then would zero the state
        mid-episode): whoever needs that guarantee calls ~/reset before starting the episode,
        as the evolver's ROS back-end does."""
        try:
            event, seed, stamp_ns = _event_fields(msg.data)
        except EventError as error:
            self.log.warning("task/events", f"task/events message ignored: {error}")
            return
        if event != "episode_start":
            return
        if stamp_ns is not None and stamp_ns == self._episode_stamp_ns:
            return  # the simulator announcing the same episode again, to a new subscriber
        if (
            stamp_ns is not None
            and self._last_stamp_ns is not None
            and (self._last_stamp_ns >= stamp_ns)
        ):
            self.log.warning(
                "late start",
                "episode_start arrived after its first readings were answered; not resetting",
            )
            return
        self._episode_stamp_ns = stamp_ns
        self.reset(seed)

    # --- sensors -------------------------------------------------------------------------------

    def _record(self, source: str, stamp: Time, store: Callable[[SensorSet], None]) -> None:
        """File one reading under its stamp (lockstep) or as the latest (free-running)."""
        key = _stamp_key(stamp)
        if not self.lockstep:
            store(self._latest)
            self._latest.stamps[source] = key
            self._received_ns[source] = self.node.get_clock().now().nanoseconds
            self._fresh = True
            return
        if key not in self._pending and len(self._pending) >= MAX_PENDING_SETS:
            del self._pending[self._least_likely_set()]
            if self._last_stamp_ns is None:
                # readings come, yet no set of one stamp ever completes: not the simulator's
                self._waiting_log.warning(
                    "unstamped",
                    "lockstep: readings arrive but never a complete set of one stamp (8 ranges, "
                    "imu and image), so nothing is computed; a real robot's sensors are not "
                    "stamped together: run with lockstep:=false (config/epuck_real.yaml)",
                )
        readings = self._pending.setdefault(key, SensorSet())
        store(readings)
        if readings.complete():
            # Sets begun before this one can no longer complete in order: a message was lost.
            while next(iter(self._pending)) != key:
                self._pending.popitem(last=False)
            del self._pending[key]
            answer = self._answers.get(key)
            if answer is not None:
                # Sent again: our answer was lost on the way; the network must not step twice.
                self._publish_command(answer, stamp)
                self.log.warning(
                    "resent", f"readings stamped {key[0]}.{key[1]:09d} came again; answer re-sent"
                )
                return
            answer = self._step(readings, stamp)
            if answer is not None:
                self._answers[key] = answer
                if len(self._answers) > ANSWERED_MEMORY:
                    self._answers.popitem(last=False)

    def _least_likely_set(self) -> tuple[int, int]:
        """The pending stamp farthest from the last one answered (the oldest before any)."""
        last = self._last_stamp_ns
        if last is None:
            return next(iter(self._pending))
        return max(self._pending, key=lambda k: abs(k[0] * 10**9 + k[1] - last))

    def _on_range(self, index: int, msg: Range) -> None:
        """ps<index>: the distance reading, converted through the IR table at step time."""

        def store(readings: SensorSet) -> None:
            readings.distances[index] = float(msg.range)

        self._record(RANGE_SOURCES[index], msg.header.stamp, store)

    def _on_imu(self, msg: Imu) -> None:
        """imu: the linear acceleration (m/s^2, gravity included)."""
        a = msg.linear_acceleration

        def store(readings: SensorSet) -> None:
            readings.acceleration = np.array([a.x, a.y, a.z], dtype=np.float64)

        self._record("imu", msg.header.stamp, store)

    def _on_image(self, msg: Image) -> None:
        """camera/image_raw: reduced to 10 x 8 grey at once (a 640 x 480 frame is large)."""
        try:
            grey = image_to_grey(msg.data, msg.width, msg.height, msg.encoding, msg.step)
        except ValueError as error:
            self.log.warning("camera/image_raw", f"camera image ignored: {error}")
            return

        def store(readings: SensorSet) -> None:
            readings.grey = grey

        self._record("camera", msg.header.stamp, store)

    def _on_timer(self) -> None:
        """Free-running: one step from the latest readings, if any arrived since the last one;
        a zero command once any input is older than input_timeout, and a log line (once, then
        every few seconds) naming the inputs still missing."""
        missing = [s for s in SOURCES if s not in self._received_ns]
        if missing:
            names = ", ".join(self._topic_names[s] for s in missing)
            self._waiting_log.warning("waiting", f"waiting for {names} (no reading yet)")
            return
        now = self.node.get_clock().now().nanoseconds
        timeout_ns = self.node.get_parameter("input_timeout").value * 1e9
        stale = [s for s in SOURCES if now - self._received_ns[s] > timeout_ns]
        if stale:
            if not self._stopped:
                self._stopped = True
                self._publish_stop()
                names = ", ".join(self._topic_names[s] for s in stale)
                self.node.get_logger().warning(
                    f"no reading from {names} for input_timeout: zero command sent"
                )
            return
        if not self._fresh:
            return
        self._fresh = self._stopped = False
        sec, nanosec = max(self._latest.stamps.values())
        stamp = interfaces.ros().JointState().header.stamp
        stamp.sec, stamp.nanosec = sec, nanosec
        self._step(self._latest, stamp)

    # --- control step --------------------------------------------------------------------------

    def _warn_no_genome(self) -> None:
        """Say once, until a genome arrives, why nothing is published."""
        if not self._warned_no_genome:
            self._warned_no_genome = True
            self.node.get_logger().warning(
                "no genome: set parameter 'genome' (7150 doubles) or 'genome_file' (.npy/.json); "
                "publishing nothing until then"
            )

    def _step(self, readings: SensorSet, stamp: Time) -> np.ndarray | None:
        """Run the core controller on one sensor set, publish command and activity; return the
        wheel speeds (2,) commanded (None without a genome)."""
        if self._controller is None:
            self._warn_no_genome()
            return None
        self._last_stamp_ns = stamp.sec * 10**9 + stamp.nanosec
        wheel_speeds, activity = self._controller.step(*readings.inputs())
        self._publish_command(wheel_speeds[0], stamp)
        state = interfaces.ros().JointState()
        state.header.stamp = stamp
        state.name = list(T.NEURON_NAMES)
        state.position = activity[0].tolist()
        self._activity_publisher.publish(state)
        return wheel_speeds[0]

    def _publish_command(self, wheel_speeds: np.ndarray, stamp: Time) -> None:
        """The wheel speeds (2,) as wheel_velocities stamped like the readings, or as cmd_vel."""
        if self.command_interface == "cmd_vel":
            twist = interfaces.ros().Twist()
            linear, angular = twist_from_wheel_speeds(
                wheel_speeds, self._wheel_radius, self._wheel_distance
            )
            twist.linear.x, twist.angular.z = float(linear), float(angular)
            self._command_publisher.publish(twist)
        else:
            wheels = interfaces.ros().JointState()
            wheels.header.stamp = stamp
            wheels.name = list(T.WHEEL_JOINTS)
            wheels.velocity = [float(v) for v in wheel_speeds]
            self._command_publisher.publish(wheels)


def _parser() -> argparse.ArgumentParser:
    """Command line of the controller node; ROS arguments follow --ros-args."""
    parser = argparse.ArgumentParser(
        prog="controller_node",
        description="tmaze RNN controller node (ROS 2 node name 'tmaze_controller').",
        epilog="Everything from --ros-args on goes to ROS, e.g. "
        "--ros-args -p genome_file:=best.npy -p lockstep:=false -p ablation:=vision",
    )
    parser.add_argument("--genome-file", help="genome .npy or .json (sets genome_file)")
    parser.add_argument(
        "--command-interface", choices=COMMAND_INTERFACES, help="sets command_interface"
    )
    parser.add_argument(
        "--free-running", action="store_true", help="timer-driven instead of lockstep"
    )
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point: parse arguments, then start ROS and spin the node until shut down."""
    return node_main(
        "controller_node",
        _parser(),
        argv,
        lambda a: {
            "genome_file": a.genome_file or None,
            "command_interface": a.command_interface,
            "lockstep": False if a.free_running else None,
        },
        lambda overrides: ControllerNode(parameter_overrides=overrides),
    )
