"""The ROS graph of `tmaze up`: the simulator, the controller and an optional recorder, each
spinning on a thread of its own in this process or, with ``processes``, each its own process as
`ros2 run tmaze <node>` would start it; with ``episodes`` it drives that many episodes through
the graph's services (as the evolver's ROS back-end does), prints each fitness and returns.

SIGINT and SIGTERM are caught here, not by rclpy (whose handler shuts the context down and
leaves this thread waiting for ever): the first interrupts the command, the graph is closed
producers first, so that the recorder's last messages settle at once and its bag is finished,
and the exit status is 130. Signals that come while it closes are ignored (closing is bounded).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tmaze_ros.entry import settle
from tmaze_ros.nodes.start import node_command
from tmaze_sim.errors import UserError

EXIT_INTERRUPTED = 130  # tmaze_cli.main's status for an interrupted command

if TYPE_CHECKING:
    from rclpy.node import Node
    from rclpy.parameter import Parameter

    from tmaze_ros.nodes.recorder_node import Recorder

WATCH = """\
tmaze graph is up (ROS_DOMAIN_ID={domain}, discovery {discovery}):
  nodes   : /tmaze_sim, /tmaze_controller{recorder}
  sensors : /ps0../ps7 (Range), /imu (Imu), /camera/image_raw (Image mono8), /odom, /clock
  commands: /wheel_velocities (JointState), /cmd_vel (Twist); activity: /rnn/activity
  events  : /task/events (String, JSON)
  services: /tmaze_sim/reset_episode, /tmaze_sim/stop_episode, /tmaze_controller/reset
watch it from another shell with the same ROS_DOMAIN_ID, e.g.
  ros2 topic echo /task/events   |   ros2 topic hz /odom   |   Foxglove on a rosbridge"""


def bring_up(
    genome_file: Path,
    *,
    lockstep: bool,
    realtime: float | None,
    record: str | None,
    episodes: int | None,
    seed: int,
    steps: int,
    processes: bool,
    task: str = "paper",
    settings: Sequence[str] = (),
) -> int:
    """Run the graph until a signal, or for ``episodes`` episodes; 0, or 130 on a signal. The
    simulator and the controller run the task preset ``task`` with ``settings`` (KNOB=VALUE) on
    top, their `task` and `task_set` parameters."""
    from tmaze_contract.env import PROFILE_FIX, profile_problem
    from tmaze_ros.interfaces import ros

    if problem := profile_problem():
        raise UserError(f"{problem}; {PROFILE_FIX}")

    rclpy = ros().rclpy

    # an empty task_set is left out: an empty list has no parameter type
    task_params = {"task": task} | ({"task_set": list(settings)} if settings else {})
    sim_params = {
        "lockstep": lockstep,
        "real_time_factor": realtime or 1.0,
        "trial_seed": seed,
        "max_steps": steps,
        "autostart": not episodes,
        **task_params,
    }
    ctl_params = {"genome_file": str(genome_file), "lockstep": lockstep, **task_params}
    rclpy.init(signal_handler_options=ros().SignalHandlerOptions.NO)
    children: list[subprocess.Popen] = []
    graph = None
    probe = ros().Node("tmaze_up")
    signals = _Signals()  # from here on, a signal closes what is up
    try:
        roles = ROLES if record else ROLES[:2]  # another recorder changes no result
        _refuse_namesakes(probe, roles, wait_s=NAMESAKE_WAIT_S)
        if processes:
            children = _start_processes(sim_params, ctl_params, record)
        else:
            graph = _InProcessGraph(sim_params, ctl_params, record)
        print(
            WATCH.format(
                domain=os.environ.get("ROS_DOMAIN_ID", "0"),
                discovery=os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET"),
                recorder=", /tmaze_recorder" if record else "",
            ),
            flush=True,
        )
        if episodes:
            _run_episodes(episodes, seed, steps)
            # one that discovery reported late, after the episodes began, would have mixed in
            _refuse_namesakes(probe, roles, own=1)
        else:
            threading.Event().wait()  # until a signal
    except KeyboardInterrupt:
        signals.received = signals.received or "SIGINT"
    finally:
        signals.closing = True
        try:
            if graph is not None:
                graph.close()
            # All at once: each node stops publishing within 0.1 s of its SIGTERM, so a recorder
            # process settles as soon as the simulator's last messages are in.
            _stop_children(children)
            probe.destroy_node()
            rclpy.try_shutdown()
        finally:
            signals.restore()
    if signals.received:
        print(f"tmaze up: {signals.received}: the graph is closed", file=sys.stderr)
        return EXIT_INTERRUPTED
    return 0


# How long discovery gets to report a node already running: 0 to 2.5 s measured on loopback
# here, at once when one is found. A namesake reported later is still caught after --episodes,
# and the nodes themselves warn about one (tmaze_ros.namesakes).
NAMESAKE_WAIT_S = 3.0
ROLES = ("/tmaze_sim", "/tmaze_controller", "/tmaze_recorder")


def _refuse_namesakes(probe: Node, names: Sequence[str], wait_s: float = 0.0, own: int = 0) -> None:
    """ValueError if more than ``own`` nodes of one of these names are on the domain (``own``:
    this graph's): another one's messages would mix with this graph's (a second controller
    answers the simulator's readings too)."""
    from tmaze_ros.namesakes import domain, find_namesakes, graph_names

    if own:
        names_now = graph_names(probe)
        found = [n for n in names if names_now.count(n) > own]
        when = "joined while the episodes ran; their results are not to be trusted"
    else:
        found = find_namesakes(probe, names, wait_s)
        when = "already running"
    if found:
        raise UserError(
            f"{', '.join(found)} {when} on ROS_DOMAIN_ID={domain()}: a second one mixes its "
            "messages into this graph's; stop it (one killed just now leaves the graph within "
            "about 20 s) or set another ROS_DOMAIN_ID"
        )


class _Signals:
    """SIGINT and SIGTERM as a KeyboardInterrupt in the main thread, the first only; installed
    whatever the inherited disposition (a script's background job inherits SIGINT ignored, and a
    `kill -INT` must still stop it)."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.received: str | None = None
        self.closing = False
        self._previous = {sig: signal.getsignal(sig) for sig in self.SIGNALS}
        for sig in self.SIGNALS:
            signal.signal(sig, self._handle)

    def _handle(self, signum: int, frame: object) -> None:
        if self.received or self.closing:
            return
        self.received = signal.Signals(signum).name
        raise KeyboardInterrupt

    def restore(self) -> None:
        for sig, old in self._previous.items():
            signal.signal(sig, old if old is not None else signal.SIG_DFL)


def _stop_children(children: list[subprocess.Popen]) -> None:
    for child in children:
        child.terminate()
    for child in children:
        try:
            child.wait(timeout=10)
        except subprocess.TimeoutExpired:
            child.kill()
            child.wait()


def _run_episodes(n: int, seed: int, steps: int) -> None:
    from tmaze_ros.ros_backend import NODE_START_TIMEOUT_S, RosEvaluator

    # the nodes were started just now (with --processes, still importing and compiling)
    with RosEvaluator(service_timeout_s=NODE_START_TIMEOUT_S) as client:
        for k in range(n):
            out = client.run_episode(seed + k, steps)
            print(
                f"episode {k + 1}/{n}: seed {seed + k}  fitness {out.fitness:.3f}  "
                f"steps {out.steps}  rewards {out.rewards}  repeats {out.repeats}  "
                f"sequence {out.reward_sequence}",
                flush=True,
            )


class _InProcessGraph:
    """The nodes in this process, each spun by its own executor on its own thread.

    (One rclpy MultiThreadedExecutor for all of them measured about 40 times slower here: a
    lockstep step took about 250 ms, as its callbacks waited on the nodes' mutually exclusive
    callback groups.)"""

    def __init__(
        self, sim_params: dict[str, Any], ctl_params: dict[str, Any], record: str | None
    ) -> None:
        from tmaze_ros.interfaces import ros
        from tmaze_ros.nodes.controller_node import ControllerNode
        from tmaze_ros.nodes.sim_node import SimNode

        def params(d: dict[str, Any]) -> list[Parameter]:
            return [ros().Parameter(k, value=v) for k, v in d.items()]

        sim = SimNode(parameter_overrides=params(sim_params))
        controller = ControllerNode(parameter_overrides=params(ctl_params))
        parts: list[SimNode | ControllerNode | Recorder] = [sim, controller]
        self.closers = [sim.destroy, controller.destroy]
        self.recorder: Recorder | None = None
        if record:
            from tmaze_ros.nodes.recorder_node import Recorder

            self.recorder = Recorder(None, record)
            parts.append(self.recorder)
            self.closers.insert(0, self.recorder.close)
        self.executors = []
        self.threads = []
        for part in parts:
            executor = ros().SingleThreadedExecutor()
            executor.add_node(part.node)
            thread = threading.Thread(target=executor.spin, daemon=True)
            thread.start()
            self.executors.append(executor)
            self.threads.append(thread)

    def close(self) -> None:
        # The simulator and controller stop first, so nothing new is published; the recorder
        # (last, its thread still spinning) then writes what is on its way and goes idle at once.
        spinning = list(zip(self.executors, self.threads, strict=True))
        producers, recorder_part = spinning[:2], spinning[2:]
        for executor, thread in producers:
            executor.shutdown()
            thread.join(timeout=5)
        if self.recorder is not None:
            recorder = self.recorder
            if not settle(lambda: recorder.messages_received, lambda: time.sleep(0.05)):
                print("tmaze up: the recorder was still receiving; stopped", file=sys.stderr)
        for executor, thread in recorder_part:
            executor.shutdown()
            thread.join(timeout=5)
        for close in self.closers:
            close()


def _start_processes(sim_params: dict, ctl_params: dict, record: str | None) -> list:
    nodes = [("sim_node", sim_params), ("controller_node", ctl_params)]
    if record:
        nodes.append(("recorder_node", {"output": record}))
    return [subprocess.Popen(node_command(name, params)) for name, params in nodes]
