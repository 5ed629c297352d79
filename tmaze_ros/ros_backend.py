"""The ROS back-end: an `Evaluator` that runs every trial as an episode of the ROS graph.

For each genome it sets the controller's `genome` parameter (rcl_interfaces/SetParameters on
`/tmaze_controller/set_parameters`); for each trial seed it sets the simulator's `trial_seed` and
`max_steps` (`/tmaze_sim/set_parameters`), zeroes the controller (`/tmaze_controller/reset`),
starts the episode (`/tmaze_sim/reset_episode`) and waits for its `episode_end` event on
`task/events`, whose outcome is the trial's. Both nodes must run in lockstep, which makes an
episode a pure function of genome and trial seed, exactly as in the fast evaluator.

The evaluator owns one rclpy node on the given context (or the default one) and spins it on its
own executor in the calling thread, so the simulator and controller may live in other processes
or in this one on another executor thread. `evaluate` must not be called from two threads at once.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING, Any

import numpy as np

from tmaze_contract import topics
from tmaze_controller.genome import validate_genomes
from tmaze_evolver.evaluation import EvaluationResult
from tmaze_evolver.fast import result_from_outcomes
from tmaze_ros import interfaces
from tmaze_ros.guard import ThrottledLog
from tmaze_sim.events import EventError, TaskEvent, parse_event
from tmaze_sim.jit_cache import FIRST_COMPILE_S
from tmaze_sim.outcome import TrialOutcome
from tmaze_sim.robot import CONTROL_PERIOD

if TYPE_CHECKING:
    from rclpy.context import Context
    from rclpy.parameter import Parameter
    from std_msgs.msg import String

SIM_NODE = "/tmaze_sim"
CONTROLLER_NODE = "/tmaze_controller"
EVENTS_TOPIC = topics.EVENTS_TOPIC
# How to bring up each node, for the error that finds it missing.
START_COMMANDS = {
    SIM_NODE: "ros2 run tmaze sim_node",
    CONTROLLER_NODE: "ros2 run tmaze controller_node",
}
# Events between one episode's start and end are few (laps, rewards); this never drops one.
EVENTS_DEPTH = 1000
LIVENESS_PERIOD_S = 1.0  # how often a waiting episode checks that both nodes are still there
# A node started just now offers its services before its construction ends (numba's compile
# among it: up to a minute on a loaded machine after an install) and answers once it spins: a
# client that starts the nodes itself waits this long for the first answers.
NODE_START_TIMEOUT_S = 2.0 * FIRST_COMPILE_S[1]


class RosBackendError(RuntimeError):
    """The ROS graph cannot run an episode: a node missing, refusing, or not answering."""


class RosEvaluator:
    """`Evaluator` (see evaluation.py) over a running `tmaze_sim` and `tmaze_controller`.

    service_timeout_s bounds the wait for a node's services (at the first evaluation), for each
    answer and for an episode's start event; an episode counts as hung once it has run slower
    than min_real_time_factor (a loaded machine can fall below 1) for episode_slack_s longer than
    its simulated length would take. Use as a context manager, or call close().
    """

    def __init__(
        self,
        context: Context | None = None,
        *,
        node_name: str = "tmaze_ros_evaluator",
        sim_node: str = SIM_NODE,
        controller_node: str = CONTROLLER_NODE,
        events_topic: str = EVENTS_TOPIC,
        service_timeout_s: float = 10.0,
        min_real_time_factor: float = 0.25,
        episode_slack_s: float = 30.0,
    ) -> None:
        ros = interfaces.ros()
        self._ros = ros
        self.sim_node, self.controller_node = sim_node, controller_node
        self.service_timeout_s = service_timeout_s
        self.min_real_time_factor = min_real_time_factor
        self.episode_slack_s = episode_slack_s
        self.node = ros.Node(node_name, context=context)
        self._log = ThrottledLog(self.node.get_logger())
        self._executor = ros.SingleThreadedExecutor(context=self.node.context)
        self._executor.add_node(self.node)
        services = {
            sim_node: {
                "set_parameters": ros.SetParameters,
                "get_parameters": ros.GetParameters,
                "reset_episode": ros.Trigger,
                "stop_episode": ros.Trigger,
            },
            controller_node: {
                "set_parameters": ros.SetParameters,
                "get_parameters": ros.GetParameters,
                "reset": ros.Trigger,
            },
        }
        self._clients = {
            (node, name): self.node.create_client(typ, f"{node}/{name}")
            for node, types in services.items()
            for name, typ in types.items()
        }
        self._events: list[TaskEvent] = []
        self._events_sub = self.node.create_subscription(
            ros.String, events_topic, self._on_event, EVENTS_DEPTH
        )
        self._connected = False
        # Wall time of the last episode's stepping, from reset_episode's answer to episode_end.
        self.last_episode_s: float | None = None

    # --- Evaluator -------------------------------------------------------------------------

    def evaluate(
        self, genomes: np.ndarray, trial_seeds: np.ndarray, max_steps: int
    ) -> EvaluationResult:
        """Run every genome on every trial seed, one episode at a time, genome-major."""
        genomes = validate_genomes(genomes)
        seeds = [int(s) for s in np.asarray(trial_seeds, np.int64).reshape(-1)]
        if max_steps < 1:
            raise ValueError(f"max_steps must be at least 1, got {max_steps}")
        outcomes: list[TrialOutcome] = []
        for genome in genomes:
            self.set_genome(genome)
            outcomes.extend(self.run_episode(seed, max_steps) for seed in seeds)
        return result_from_outcomes(outcomes, len(genomes), len(seeds))

    # --- episodes --------------------------------------------------------------------------

    def set_genome(self, genome: np.ndarray) -> None:
        """Give the controller this genome (which also zeroes its state)."""
        self.connect()
        values = np.asarray(genome, np.float64).tolist()
        self._set_parameters(
            self.controller_node,
            [self._ros.Parameter("genome", self._ros.Parameter.Type.DOUBLE_ARRAY, values)],
        )

    def run_episode(self, seed: int, max_steps: int) -> TrialOutcome:
        """One episode with the controller's current genome; its `episode_end` outcome."""
        self.connect()
        P = self._ros.Parameter
        self._set_parameters(
            self.sim_node,
            [P("trial_seed", P.Type.INTEGER, int(seed)), P("max_steps", P.Type.INTEGER, max_steps)],
        )
        self._trigger(self.controller_node, "reset")
        # The episode may end before the reset's answer arrives: collect events from here on.
        self._events.clear()
        self._trigger(self.sim_node, "reset_episode")
        stepping = time.perf_counter()
        outcome = self._await_end(seed, max_steps)
        self.last_episode_s = time.perf_counter() - stepping
        return outcome

    def _await_end(self, seed: int, max_steps: int) -> TrialOutcome:
        """The first episode_end after this episode's episode_start (an older end is skipped)."""
        now = time.monotonic()
        timeout = max_steps * CONTROL_PERIOD / self.min_real_time_factor + self.episode_slack_s
        deadline, start_deadline = now + timeout, now + self.service_timeout_s
        next_check = now + LIVENESS_PERIOD_S
        started = False
        read = 0
        while True:
            for event in self._events[read:]:
                if event.get("event") == "episode_start" and event.get("seed") == seed:
                    started = True
                elif started and event.get("event") == "episode_end":
                    # the sim node sends no reflex_active_fraction: it is None here
                    return TrialOutcome.from_dict(event)
            read = len(self._events)
            now = time.monotonic()
            if not started and now > start_deadline:
                # The simulator publishes episode_start before it answers reset_episode.
                raise RosBackendError(
                    f"{self.sim_node} started an episode (trial seed {seed}) but no episode_start "
                    f"reached {self._events_sub.topic_name} within {self.service_timeout_s:.0f} s"
                )
            if now > deadline:
                raise RosBackendError(
                    f"episode with trial seed {seed} did not end within {timeout:.0f} s; is the "
                    f"controller {self.controller_node} in lockstep and publishing "
                    "wheel_velocities to the simulator?"
                )
            if now > next_check:
                next_check = now + LIVENESS_PERIOD_S
                for node in (self.sim_node, self.controller_node):
                    if not self._clients[node, "set_parameters"].service_is_ready():
                        raise RosBackendError(
                            f"{node} left the ROS graph during the episode (trial seed {seed}); "
                            + self._start_hint(node)
                        )
            self._executor.spin_once(timeout_sec=0.1)

    def _on_event(self, msg: String) -> None:
        try:
            self._events.append(parse_event(msg.data))
        except EventError as error:
            self._log.warning("task/events", f"task/events message ignored: {error}")

    # --- graph ------------------------------------------------------------------------------

    def connect(self) -> None:
        """Once: wait for both nodes, check they run in lockstep, end any running episode."""
        if self._connected:
            return
        for node in (self.sim_node, self.controller_node):
            client = self._clients[node, "set_parameters"]
            if not client.wait_for_service(timeout_sec=self.service_timeout_s):
                raise RosBackendError(
                    f"no node {node} in the ROS graph after {self.service_timeout_s:.0f} s "
                    f"(service {client.srv_name} missing); " + self._start_hint(node)
                )
            if self._get_parameter(node, "lockstep") is not True:
                raise RosBackendError(
                    f"{node} runs free (lockstep false): its episodes would depend on timing, not "
                    "only on genome and trial seed; restart it with -p lockstep:=true"
                )
        deadline = time.monotonic() + self.service_timeout_s
        while self._events_sub.get_publisher_count() == 0:
            if time.monotonic() > deadline:
                raise RosBackendError(
                    f"{self.sim_node} serves parameters but publishes no "
                    f"{self._events_sub.topic_name} (a different namespace or remapping?)"
                )
            self._executor.spin_once(timeout_sec=0.05)
        # An autostarted episode would run on when the genome arrives; its in-flight commands
        # must be ignored by an idle simulator, not taken by our first episode.
        self._trigger(self.sim_node, "stop_episode")
        self._connected = True

    def _start_hint(self, node: str) -> str:
        command = START_COMMANDS.get(node, f"the node {node}")
        domain = self.node.context.get_domain_id()
        return f"start it with `{command}` in ROS_DOMAIN_ID={domain}"

    def _call(self, node: str, service: str, request: object) -> Any:
        """Call one service and return its response, or raise naming the node."""
        client = self._clients[node, service]
        if not client.wait_for_service(timeout_sec=self.service_timeout_s):
            raise RosBackendError(f"{client.srv_name} unavailable; " + self._start_hint(node))
        future = client.call_async(request)
        self._executor.spin_until_future_complete(future, timeout_sec=self.service_timeout_s)
        if not future.done():
            client.remove_pending_request(future)
            raise RosBackendError(
                f"{client.srv_name} did not answer within {self.service_timeout_s:.0f} s"
            )
        return future.result()

    def _trigger(self, node: str, service: str) -> None:
        self._call(node, service, self._ros.Trigger.Request())

    def _set_parameters(self, node: str, parameters: list[Parameter]) -> None:
        request = self._ros.SetParameters.Request(
            parameters=[p.to_parameter_msg() for p in parameters]
        )
        results = self._call(node, "set_parameters", request).results
        for parameter, result in zip(parameters, results, strict=True):
            if not result.successful:
                raise RosBackendError(f"{node} refused parameter {parameter.name}: {result.reason}")

    def _get_parameter(self, node: str, name: str) -> Any:
        response = self._call(node, "get_parameters", self._ros.GetParameters.Request(names=[name]))
        return self._ros.parameter_value_to_python(response.values[0]) if response.values else None

    # --- lifetime ---------------------------------------------------------------------------

    def close(self) -> None:
        """Destroy the evaluator's node and executor."""
        self._executor.shutdown()
        self.node.destroy_node()

    def __enter__(self) -> RosEvaluator:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
