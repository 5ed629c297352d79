"""`sim_node` (ROS node `tmaze_sim`): the batch simulator with N = 1 behind e-puck topics.

Publishes, after every control step, `ps0`..`ps7` (Range), `imu`, `camera/image_raw` (mono8),
`odom` (ground truth), `/clock` and task events on `task/events` (std_msgs/String, JSON), and
drives the wheels from `wheel_velocities` (JointState) or `cmd_vel` (Twist), as epuck_ros2.

Episodes: `~/reset_episode` (std_srvs/Trigger) starts one with the `trial_seed` parameter (set
it first with SetParameters), publishing `episode_start`, then the step-0 readings; the
episode ends with an `episode_end` event carrying the outcome, and the node idles until the
next reset. Sim time runs on across episodes.

Lockstep (`lockstep:=true`, default): the simulator advances exactly when the command
answering the last readings arrives (a JointState whose header stamp equals theirs; any
cmd_vel). Free-running: a timer steps at `real_time_factor` x real time with the latest
command, and wheels stop when the last command is older than `command_timeout` (0.5 s of sim
time). A command that is NaN, infinite (also once converted to wheel speeds: a cmd_vel of 1e308
m/s) or of the wrong length is refused with a warning and stops the wheels; in lockstep the step
then runs with the wheels stopped, so an episode never hangs on it. In lockstep only a
JointState answering the readings last sent steps the world (a cmd_vel carries no stamp, so it
cannot say which readings it answers); readings nobody answers are sent again every 0.5 s, with a
warning from the third time on. Commands are taken raw, 1000 deep: in lockstep any other stamp
is dropped before it is decoded, so a flood of them (2000 a second) neither pushes the answer out
of the queue nor starves the loop.

No callback ends the node on bad data: whatever one raises is logged and the message dropped,
and repeated warnings of one kind are logged at most once a second with a count (tmaze_ros.guard).

Announcements: `autostart` starts the first episode once something subscribes to `task/events`
(a controller, a recorder, the evolver) and the subscriptions to every topic of the node have
stopped changing for 0.5 s (discovery matches a recorder's topics one by one), or after 5 s
without subscribers; and whenever another subscriber is matched during an episode its
`episode_start` is published again (the same event, stamp included), so a recorder that joins
late still learns which episode it records (the bag reader takes a repeat as the same start,
and says that an episode whose first steps were not recorded is not a trial).

Parameters: `lockstep`, `real_time_factor` and `autostart` are read-only (they shape the node at
start-up); `max_steps` (1..10,000,000, read at each episode start), `trial_seed` (>= 0),
`command_timeout` (s, > 0) and `real_time_factor` (0.01..1000) refuse values out of range.
`task` (read-only, a preset of tmaze_sim.task_config.TASK_PRESETS, default paper) and
`task_set` (read-only, KNOB=VALUE strings on top of it, as `tmaze evolve --set` takes them) are
the task's free choices the world runs (docs/design.md §5.2); the controller node takes the same
two for its reflex. `robot_description` (read-only, default true): the node latches the
e-puck's URDF on `robot_description` and its sensor frames on /tf_static itself
(tmaze_ros.description); the launch file sets it false and starts robot_state_publisher (or
description_node) instead.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from collections.abc import Sequence
from functools import partial
from typing import TYPE_CHECKING

import numpy as np

from tmaze_contract import scene
from tmaze_contract import topics as T  # noqa: N812
from tmaze_contract.cdr import cdr_stamp_ns
from tmaze_ros import interfaces
from tmaze_ros.description import publish_robot_model
from tmaze_ros.entry import node_main
from tmaze_ros.guard import ThrottledLog, guarded
from tmaze_ros.namesakes import watch_namesakes
from tmaze_ros.params import declare_task, task_of
from tmaze_ros.params import descriptor as _descriptor
from tmaze_sim import kernels, robot
from tmaze_sim.batch import BatchSimulator, Readings
from tmaze_sim.events import TaskEvent
from tmaze_sim.jit_cache import compiling
from tmaze_sim.outcome import TrialOutcome
from tmaze_sim.rollout import trial_outcomes

if TYPE_CHECKING:
    from geometry_msgs.msg import Twist
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from sensor_msgs.msg import JointState
    from std_srvs.srv import Trigger
from tmaze_sim.scene import maze_markers
from tmaze_sim.task_config import TIMEOUT_STEPS

CONTROL_PERIOD_NS = round(robot.CONTROL_PERIOD * 1e9)
LOCKSTEP_RESEND_S = 0.5  # wall time without an answer before the readings are sent again
RESENDS_BEFORE_WARNING = 3
ANNOUNCE_PERIOD_S = 0.1  # how often new task/events subscribers are looked for
AUTOSTART_SETTLE_S = 0.5  # matched subscriptions unchanged this long: discovery is done
AUTOSTART_WAIT_S = 5.0  # a lone simulator (driven by cmd_vel, watched on odom) starts anyway
MAX_STEPS_LIMIT = 10_000_000
REAL_TIME_FACTOR_RANGE = (0.01, 1000.0)
# The compiled kernels that building the simulator calls, compiled there on a first start (the
# two a step adds, apply_command and changed_rows, take 0.1 s).
INIT_KERNELS = (
    kernels._cast_all,
    kernels._counter_bits,
    kernels.box_muller,
    kernels.cast_rays,
    kernels.counter_uniforms_of_rows,
    kernels.move_doors,
    kernels.readings,
    kernels.task_flags,
)
# The camera's pinhole model, beside its images (image_transport's name for it).
CAMERA_INFO_TOPIC = "camera/camera_info"


def camera_intrinsics() -> tuple[float, float, float]:
    """fx (= fy, square pixels), cx, cy of the camera in pixels, as sensing.py casts its rays:
    pixel i's centre is i + 0.5 - width / 2 pixels from the optical axis, so in CameraInfo's
    convention (pixel centres at whole numbers) the axis is at width / 2 - 0.5."""
    fx = (robot.CAMERA_WIDTH / 2) / math.tan(robot.CAMERA_HFOV / 2)
    return fx, robot.CAMERA_WIDTH / 2 - 0.5, robot.CAMERA_HEIGHT / 2 - 0.5


def command_problem(names: Sequence[str], velocity: Sequence[float]) -> str | None:
    """Why a JointState wheel command is unusable, or None."""
    if len(velocity) != 2:
        return f"needs 2 wheel velocities, got {len(velocity)}"
    if names and list(names) != list(T.WHEEL_JOINTS):
        return f"joint names must be {list(T.WHEEL_JOINTS)}, got {list(names)}"
    if not np.isfinite(np.asarray(velocity, float)).all():
        return f"wheel velocities must be finite, got {list(velocity)}"
    return None


def twist_command(linear: float, angular: float) -> tuple[np.ndarray, str | None]:
    """Wheel speeds of a cmd_vel as the epuck_ros2 driver sets them (tmaze_sim.robot), checked
    after the conversion (1e308 m/s overflows to inf)."""
    with np.errstate(over="ignore", invalid="ignore"):
        wheels = robot.driver_wheel_speeds(float(linear), float(angular))
    if not np.isfinite(wheels).all():
        return np.zeros(2), f"not finite as wheel speeds: linear.x {linear}, angular.z {angular}"
    return wheels, None


class SimNode:
    """The simulator node; `.node` is the rclpy Node to spin."""

    def __init__(
        self,
        *,
        context: Context | None = None,
        parameter_overrides: list[Parameter] | None = None,
    ) -> None:
        ros = self.ros = interfaces.ros()
        self.node = ros.Node(
            "tmaze_sim", context=context, parameter_overrides=parameter_overrides or []
        )
        n = self.node
        self.log = ThrottledLog(n.get_logger())
        try:
            self._declare_parameters()
        except Exception:
            n.destroy_node()  # a refused start-up parameter must not leak a live node
            raise
        autostart = bool(n.get_parameter("autostart").value)

        depth = T.DEFAULT_QOS.depth
        rel = T.relative
        self.pub_events = n.create_publisher(ros.String, rel(T.EVENTS_TOPIC), depth)
        self.pub_ranges = [n.create_publisher(ros.Range, rel(t), depth) for t in T.RANGE_TOPICS]
        self.pub_imu = n.create_publisher(ros.Imu, rel(T.IMU_TOPIC), depth)
        self.pub_image = n.create_publisher(ros.Image, rel(T.CAMERA_TOPIC), depth)
        self.pub_camera_info = n.create_publisher(ros.CameraInfo, CAMERA_INFO_TOPIC, depth)
        self.pub_odom = n.create_publisher(ros.Odometry, rel(T.ODOM_TOPIC), depth)
        clock_qos = ros.QoSProfile(
            depth=T.CLOCK_QOS.depth, reliability=ros.ReliabilityPolicy.BEST_EFFORT
        )
        self.pub_clock = n.create_publisher(ros.Clock, T.CLOCK_TOPIC, clock_qos)
        self._create_scene_publishers()
        guard = partial(guarded, self.log)
        # Raw, so that in lockstep a command that answers nothing is dropped unread (a flood of
        # them at 2000 Hz must not starve the one awaited), and deep (T.INPUT_QUEUE_DEPTH).
        n.create_subscription(
            ros.JointState,
            rel(T.WHEEL_TOPIC),
            guard("wheel_velocities", self._on_wheels_raw),
            T.INPUT_QUEUE_DEPTH,
            raw=True,
        )
        n.create_subscription(
            ros.Twist,
            "cmd_vel",
            guard("cmd_vel", self._on_cmd_vel_raw),
            T.INPUT_QUEUE_DEPTH,
            raw=True,
        )
        services = ros.QoSProfile(depth=T.SERVICE_QUEUE_DEPTH)
        n.create_service(
            ros.Trigger,
            "~/reset_episode",
            guard("reset_episode", self._on_reset),
            qos_profile=services,
        )
        n.create_service(
            ros.Trigger,
            "~/stop_episode",
            guard("stop_episode", self._on_stop),
            qos_profile=services,
        )

        self._message_templates()
        with compiling(n.get_logger(), *INIT_KERNELS):
            self.sim = BatchSimulator(1, max_steps=self.max_steps, nthread=1, task=self.task)
        self.time_ns = 0  # sim time, monotonic across episodes
        self.running = False
        self.readings: Readings = self.sim.readings  # refilled in place by reset and step
        self.command = np.zeros(2)
        self.command_time_ns = -(10**18)
        self.episodes = 0
        self.last_outcome: TrialOutcome | None = None
        self._last_publish = 0.0
        self._resends = 0  # readings sent again without an answer, this step
        self._start_event: TaskEvent | None = None
        self._listeners = 0  # task/events subscribers when the episode was last announced
        self._autostart_by = time.monotonic() + AUTOSTART_WAIT_S if autostart else None
        self._matched: tuple[int, ...] = ()
        self._matched_since = time.monotonic()
        # The simulator makes sim time (/clock) and never runs on it: on use_sim_time its timers
        # would wait for the clock they drive (lockstep: no resend, a deadlock; free-running:
        # each step's /clock fires the next at once, 38.7x instead of 1x).
        steady = ros.RclpyClock(clock_type=ros.ClockType.STEADY_TIME)
        if self.lockstep:
            # a controller that joined late (or lost a message) gets the readings again
            n.create_timer(LOCKSTEP_RESEND_S, guard("resend", self._on_resend_timer), clock=steady)
        else:
            n.create_timer(
                robot.CONTROL_PERIOD / self.real_time_factor,
                guard("step", self._on_timer),
                clock=steady,
            )
        n.create_timer(ANNOUNCE_PERIOD_S, guard("announce", self._on_announce_timer), clock=steady)
        watch_namesakes(n)  # a second simulator on the domain would mix in its messages
        if n.get_parameter("use_sim_time").value:
            n.get_logger().info(
                "use_sim_time ignored: sim_node publishes /clock and steps on the steady clock"
            )
        mode = "lockstep" if self.lockstep else f"free-running at {self.real_time_factor:g}x"
        task = " ".join(f"{k}={v}" for k, v in self.task.changed().items()) or "paper"
        n.get_logger().info(
            f"simulator up: {mode}, task {task}, episodes of at most {self.max_steps} steps, "
            + (
                f"the first with seed {n.get_parameter('trial_seed').value} once a controller or "
                "recorder listens"
                if autostart
                else "waiting for ~/reset_episode"
            )
        )
        self._on_announce_timer()

    def _declare_parameters(self) -> None:
        n = self.node
        self.lockstep = bool(
            n.declare_parameter(
                "lockstep",
                True,
                _descriptor("step only on the command answering the readings", read_only=True),
            ).value
        )
        self.real_time_factor = float(
            n.declare_parameter(
                "real_time_factor",
                1.0,
                _descriptor(
                    "free-running speed; fixed at start-up",
                    read_only=True,
                    floats=REAL_TIME_FACTOR_RANGE,
                ),
            ).value
        )
        n.declare_parameter(
            "trial_seed", 0, _descriptor("seed of the next episode", integers=(0, 2**63 - 1))
        )
        self.max_steps = int(
            n.declare_parameter(
                "max_steps",
                TIMEOUT_STEPS,
                _descriptor("steps of the next episode at most", integers=(1, MAX_STEPS_LIMIT)),
            ).value
        )
        self.command_timeout = float(
            n.declare_parameter(
                "command_timeout",
                0.5,
                _descriptor("s of sim time a free-running command lasts", floats=(1e-3, 3600.0)),
            ).value
        )
        n.declare_parameter(
            "autostart", True, _descriptor("start an episode at start-up", read_only=True)
        )
        self.frame_prefix = str(
            n.declare_parameter(
                "frame_prefix",
                scene.frame_prefix(n.get_namespace()),
                _descriptor(
                    "before every frame id, so that robots sharing /tf have frames of their "
                    "own (default: the namespace's, robot1/ in /robot1; none in /)",
                    read_only=True,
                ),
            ).value
        )
        self.robot_description = bool(
            n.declare_parameter(
                "robot_description",
                True,
                _descriptor(
                    "latch the e-puck's URDF on robot_description and its sensor frames on "
                    "/tf_static (false: robot_state_publisher or description_node does)",
                    read_only=True,
                ),
            ).value
        )
        declare_task(n, read_only=True)
        self.task = task_of(n)
        self.marker_bins = bool(
            n.declare_parameter(
                "marker_bins",
                False,
                _descriptor("maze/markers shows the analysis bins too", read_only=True),
            ).value
        )

    def _create_scene_publishers(self) -> None:
        """The maze as latched markers (relative `maze/markers`, odom frame), the robot model
        (`robot_description` and a latched /tf_static, tmaze_ros.description) unless
        `robot_description` is false, and with tf2_msgs (a ROS 2 install; it has no wheel on
        the package index) /tf. All are published as CDR built from the message definitions
        (tmaze_contract.scene), the same bytes the bags hold."""
        ros, n = self.ros, self.node
        latched = ros.QoSProfile(
            depth=scene.LATCHED.depth, durability=ros.DurabilityPolicy.TRANSIENT_LOCAL
        )
        self.pub_markers = n.create_publisher(
            ros.MarkerArray, T.relative(scene.MARKERS_TOPIC), latched
        )
        # robot_state_publisher's topics and QoS: RViz's RobotModel and Foxglove read them
        # (unless the launch file's robot_state_publisher or description_node publishes them)
        self._robot_model = (
            publish_robot_model(n, "sim", self.frame_prefix) if self.robot_description else []
        )
        self._doors_shown: np.ndarray | None = None
        if ros.TFMessage is None:
            self.pub_tf = None
            n.get_logger().info(
                "no tf2_msgs Python package: no /tf or /tf_static (bags still get them); "
                "the maze markers are in the odom frame"
            )
            return
        tf_qos = ros.QoSProfile(depth=scene.TF_QOS.depth)
        self.pub_tf = n.create_publisher(ros.TFMessage, scene.TF_TOPIC, tf_qos)

    def _publish_maze(self) -> None:
        """The maze markers, when the doors differ from those last shown."""
        doors = self.sim.task.door_closed[0]
        if self._doors_shown is not None and np.array_equal(doors, self._doors_shown):
            return
        self._doors_shown = doors.copy()
        markers = maze_markers(self.sim.maze, doors, bins=self.marker_bins)
        frame = self.frame_prefix + T.ODOM_FRAME
        self.pub_markers.publish(scene.markers_cdr(markers, self.time_ns, frame))

    def destroy(self) -> None:
        state = "one running" if self.running else "none running"
        self.node.get_logger().info(f"simulator down after {self.episodes} episodes ({state})")
        self.node.destroy_node()

    # --- episodes ------------------------------------------------------------------------
    def start_episode(self, seed: int) -> None:
        """Reset the world with this trial seed and publish step 0."""
        self.sim.task.max_steps = int(self.node.get_parameter("max_steps").value)
        self.readings = self.sim.reset(np.array([seed]))
        self.command[:] = 0.0
        self.running = True
        self.episodes += 1
        # a fresh stamp: a late answer to the last episode's final readings cannot count here
        self.time_ns += CONTROL_PERIOD_NS
        self._resends = 0
        self._start_event = {
            "event": "episode_start",
            "step": 0,
            "seed": int(seed),
            "stamp_ns": self.time_ns,
        }
        self._listeners = self.pub_events.get_subscription_count()
        self._event(self._start_event)
        self._publish_readings()
        self._publish_maze()
        self.node.get_logger().info(
            f"episode {self.episodes} started: seed {seed}, at most {self.sim.task.max_steps} steps"
        )

    def _finish(self) -> None:
        out = trial_outcomes(self.sim)[0]
        self.last_outcome = out
        self.running = False
        self._event(out.end_event())
        self.node.get_logger().info(
            f"episode {self.episodes} ended after {out.steps} steps: fitness "
            f"{out.fitness:.2f}, rewards {out.rewards}, repeats {out.repeats}, "
            f"routes {out.routes_completed}, arms {out.reward_sequence}"
        )

    def _on_reset(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        seed = int(self.node.get_parameter("trial_seed").value)
        self.start_episode(seed)
        response.success, response.message = True, f"episode {self.episodes} started, seed {seed}"
        return response

    def _on_stop(self, request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        was = self.running
        if was:
            self._finish()
        response.success, response.message = was, "stopped" if was else "no episode running"
        return response

    # --- commands ------------------------------------------------------------------------
    def _on_wheels_raw(self, data: bytes) -> None:
        """wheel_velocities as CDR: in lockstep only the one stamped like the readings last sent
        is read (a stamp is the first 8 bytes); any other is an old answer, a duplicate or not
        ours (a later stamp, warned about), and costs no decoding."""
        if self.lockstep:
            try:
                stamp = cdr_stamp_ns(data)
            except ValueError:
                return  # no stamp of ours
            if stamp > self.time_ns:  # no late answer of ours: a stray publisher's
                self.log.warning(
                    "wheel_velocities",
                    f"wheel_velocities stamped {stamp} ns, after the readings last sent "
                    f"({self.time_ns} ns), answers nothing: dropped",
                )
            if not self.running or stamp != self.time_ns:
                return
        self._on_wheels(self.ros.deserialize_message(data, self.ros.JointState))

    def _on_cmd_vel_raw(self, data: bytes) -> None:
        if self.lockstep:
            self.log.warning(
                "cmd_vel lockstep",
                "cmd_vel ignored: in lockstep the simulator steps on the wheel_velocities "
                "answering its readings (a Twist has no stamp); run it free-running for cmd_vel",
            )
            return
        self._on_cmd_vel(self.ros.deserialize_message(data, self.ros.Twist))

    def _on_wheels(self, msg: JointState) -> None:
        problem = command_problem(msg.name, msg.velocity)
        stamp = msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        if problem:
            self.log.warning(
                "wheel_velocities", f"wheel_velocities refused ({problem}): wheels stopped"
            )
            self._command(np.zeros(2), stamp)
            return
        self._command(np.asarray(msg.velocity, float), stamp)

    def _on_cmd_vel(self, msg: Twist) -> None:
        wheels, problem = twist_command(msg.linear.x, msg.angular.z)
        if problem:
            self.log.warning("cmd_vel", f"cmd_vel refused ({problem}): wheels stopped")
        self._command(wheels, None)

    def _command(self, wheels: np.ndarray, stamp_ns: int | None) -> None:
        """Store a command; in lockstep, only the one answering the current readings steps the
        world (any other is an old answer, a duplicate or not ours)."""
        self.command = wheels
        self.command_time_ns = self.time_ns
        if self.lockstep and self.running and stamp_ns == self.time_ns:
            self._advance(wheels)

    def _on_resend_timer(self) -> None:
        if self.running and time.monotonic() - self._last_publish > LOCKSTEP_RESEND_S:
            self._resends += 1
            if self._resends >= RESENDS_BEFORE_WARNING:
                self.log.warning(
                    "unanswered",
                    f"readings of step {self.sim.task.steps[0]} (stamp {self.time_ns} ns) sent "
                    f"{self._resends + 1} times without an answer: is a controller running in "
                    "lockstep, and is wheel_velocities not flooded?",
                )
            self._publish_readings()

    def _on_announce_timer(self) -> None:
        """Start the first episode once someone listens; announce a running one to newcomers."""
        listeners = self.pub_events.get_subscription_count()
        if self._autostart_by is not None:
            now = time.monotonic()
            publishers = (*self.pub_ranges, self.pub_imu, self.pub_image, self.pub_odom)
            matched = (listeners, *(p.get_subscription_count() for p in publishers))
            if matched != self._matched:
                self._matched, self._matched_since = matched, now
            settled = listeners and now - self._matched_since >= AUTOSTART_SETTLE_S
            if settled or now > self._autostart_by:
                self._autostart_by = None
                self.start_episode(int(self.node.get_parameter("trial_seed").value))
            return
        if self.running and self._start_event is not None and listeners > self._listeners:
            self._event(self._start_event)
        self._listeners = listeners

    def _on_timer(self) -> None:
        if not self.running:
            return
        stale = self.time_ns - self.command_time_ns > self.command_timeout * 1e9
        self._advance(np.zeros(2) if stale else self.command)

    # --- stepping and publishing ---------------------------------------------------------
    def _advance(self, wheels: np.ndarray) -> None:
        self.readings, events = self.sim.step(wheels[None])
        self.time_ns += CONTROL_PERIOD_NS
        self._resends = 0
        self._publish_readings()
        self._publish_maze()
        for _, ev in events:
            self._event(ev)
        if self.sim.done[0]:
            self._finish()

    def _event(self, event: TaskEvent) -> None:
        self.pub_events.publish(self.ros.String(data=json.dumps(event)))

    def _message_templates(self) -> None:
        """Messages built once; each step only writes the stamp and the readings into them."""
        m = self.ros
        prefix = self.frame_prefix
        self._ranges = []
        for frame in T.RANGE_FRAMES:
            r = m.Range()
            r.header.frame_id, r.radiation_type = prefix + frame, T.RANGE_RADIATION_TYPE
            r.field_of_view, r.min_range, r.max_range = (
                T.RANGE_FIELD_OF_VIEW,
                T.RANGE_MIN,
                T.RANGE_MAX,
            )
            self._ranges.append(r)
        self._imu = m.Imu()
        self._imu.header.frame_id = prefix + T.IMU_FRAME
        self._imu.orientation_covariance[0] = -1.0
        self._imu.angular_velocity_covariance[0] = -1.0
        self._image = m.Image()
        self._image.header.frame_id = prefix + T.CAMERA_OPTICAL_FRAME
        self._image.height, self._image.width = robot.CAMERA_HEIGHT, robot.CAMERA_WIDTH
        self._image.encoding, self._image.step = T.IMAGE_ENCODING, robot.CAMERA_WIDTH
        self._camera_info = m.CameraInfo()
        info = self._camera_info
        info.header.frame_id = self._image.header.frame_id
        info.height, info.width = robot.CAMERA_HEIGHT, robot.CAMERA_WIDTH
        info.distortion_model, info.d = "plumb_bob", [0.0] * 5
        fx, cx, cy = camera_intrinsics()
        info.k = [fx, 0.0, cx, 0.0, fx, cy, 0.0, 0.0, 1.0]
        info.r = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        info.p = [fx, 0.0, cx, 0.0, 0.0, fx, cy, 0.0, 0.0, 0.0, 1.0, 0.0]
        self._odom = m.Odometry()
        self._odom.header.frame_id = prefix + T.ODOM_FRAME
        self._odom.child_frame_id = prefix + T.BASE_FRAME
        self._clock = m.Clock()

    def _publish_readings(self) -> None:
        r = self.readings
        self._last_publish = time.monotonic()
        stamp = self._clock.clock
        stamp.sec, stamp.nanosec = self.time_ns // 10**9, self.time_ns % 10**9
        self.pub_clock.publish(self._clock)
        for pub, msg, value in zip(
            self.pub_ranges, self._ranges, r.ranges[0].tolist(), strict=True
        ):
            msg.header.stamp = stamp
            msg.range = value
            pub.publish(msg)
        imu = self._imu
        imu.header.stamp = stamp
        acc = imu.linear_acceleration
        acc.x, acc.y, acc.z = r.accel[0].tolist()
        self.pub_imu.publish(imu)
        self._image.header.stamp = stamp
        self._image.data = r.image[0].tobytes()
        self.pub_image.publish(self._image)
        self._camera_info.header.stamp = stamp
        self.pub_camera_info.publish(self._camera_info)
        odom = self._odom
        odom.header.stamp = stamp
        x, y, yaw = r.pose[0].tolist()
        pose = odom.pose.pose
        pose.position.x, pose.position.y = x, y
        pose.orientation.z, pose.orientation.w = math.sin(yaw / 2), math.cos(yaw / 2)
        odom.twist.twist.linear.x, odom.twist.twist.angular.z = r.twist[0].tolist()
        self.pub_odom.publish(odom)
        if self.pub_tf is not None:
            stamps = np.array([self.time_ns])
            self.pub_tf.publish(scene.odom_tf_cdr(stamps, r.pose[:1], self.frame_prefix)[0])


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="sim_node",
        description="tmaze MuJoCo simulator node (ROS 2 node name 'tmaze_sim').",
        epilog="Everything from --ros-args on goes to ROS, e.g. --ros-args -p lockstep:=false "
        "-p real_time_factor:=5.0 -p trial_seed:=3",
    )
    p.add_argument("--free-running", action="store_true", help="timer-driven, not lockstep")
    p.add_argument("--real-time-factor", type=float, help="sets real_time_factor")
    p.add_argument("--seed", type=int, help="sets trial_seed")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Console entry point: parse arguments, start ROS, spin until shut down."""
    return node_main(
        "sim_node",
        _parser(),
        argv,
        lambda a: {
            "lockstep": False if a.free_running else None,
            "real_time_factor": a.real_time_factor,
            "trial_seed": a.seed,
        },
        lambda overrides: SimNode(parameter_overrides=overrides),
    )
