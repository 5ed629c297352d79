"""`tmaze up`: bring up the ROS graph (simulator, controller, optional recorder).

In one process each node spins on a thread of its own; with `--processes` each runs as its
own process, as `ros2 run tmaze <node>` would start it. With `--episodes N` the command drives
N episodes through the graph's services (as the evolver's ROS back-end does), prints each
fitness and exits; without it the graph runs until Ctrl-C.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

from tmaze_ros.entry import settle
from tmaze_sim.task import TIMEOUT_STEPS

if TYPE_CHECKING:
    from rclpy.parameter import Parameter

    from tmaze_analysis.recorder_node import Recorder

DEFAULT_GENOME = "example_genome.json"  # an agent evolved with `tmaze evolve --preset quick`

WATCH = """\
tmaze graph is up (ROS_DOMAIN_ID={domain}, discovery {discovery}):
  nodes   : /tmaze_sim, /tmaze_controller{recorder}
  sensors : /ps0../ps7 (Range), /imu (Imu), /camera/image_raw (Image mono8), /odom, /clock
  commands: /wheel_velocities (JointState), /cmd_vel (Twist); activity: /rnn/activity
  events  : /task/events (String, JSON)
  services: /tmaze_sim/reset_episode, /tmaze_sim/stop_episode, /tmaze_controller/reset
watch it from another shell with the same ROS_DOMAIN_ID, e.g.
  ros2 topic echo /task/events   |   ros2 topic hz /odom   |   Foxglove on a rosbridge"""


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("up", help="bring up the simulator and controller nodes (ROS graph)")
    p.add_argument(
        "--genome", help=f"genome file (.npy/.json); default: the bundled {DEFAULT_GENOME}"
    )
    mode = p.add_mutually_exclusive_group()
    mode.add_argument(
        "--lockstep", action="store_true", help="the simulator waits for every command (default)"
    )
    mode.add_argument(
        "--realtime", type=float, metavar="FACTOR", help="free-running at FACTOR x real time"
    )
    p.add_argument("--record", metavar="DIR", help="record every topic to this bag directory")
    p.add_argument("--episodes", type=int, help="run N episodes, print their fitness, exit")
    p.add_argument("--seed", type=int, default=0, help="trial seed of the first episode (0)")
    p.add_argument(
        "--steps",
        type=int,
        default=TIMEOUT_STEPS,
        help=f"episode timeout in steps ({TIMEOUT_STEPS})",
    )
    p.add_argument("--processes", action="store_true", help="one process per node")
    p.set_defaults(func=run)


def default_genome_path() -> Path:
    """The example genome installed with the package (share/tmaze/config, found through the
    ament index, else under this environment's prefix), or the checkout's."""
    shares = [Path(sys.prefix) / "share" / "tmaze"]
    try:
        from ament_index_python.packages import get_package_share_directory

        shares.insert(0, Path(get_package_share_directory("tmaze")))
    except (ImportError, LookupError, ValueError, OSError):  # OSError: no AMENT_PREFIX_PATH
        pass
    checkout = Path(__file__).resolve().parents[1]
    for root in [*shares, checkout]:
        if (root / "config" / DEFAULT_GENOME).is_file():
            return root / "config" / DEFAULT_GENOME
    return checkout / "config" / DEFAULT_GENOME


def run(args: argparse.Namespace) -> int:
    from tmaze_controller.genome import load_genome

    genome_file = Path(args.genome) if args.genome else default_genome_path()
    load_genome(genome_file)  # a clear error now rather than inside a node
    if args.episodes is not None and args.episodes < 1:
        raise ValueError(f"--episodes must be at least 1, got {args.episodes}")
    lockstep = args.realtime is None
    if args.episodes and not lockstep:
        raise ValueError("--episodes drives episodes in lockstep; drop --realtime")
    if args.realtime is not None and args.realtime <= 0:
        raise ValueError(f"--realtime must be positive, got {args.realtime}")

    import os

    from tmaze_ros.interfaces import ros

    rclpy = ros().rclpy

    sim_params = {
        "lockstep": lockstep,
        "real_time_factor": args.realtime or 1.0,
        "trial_seed": args.seed,
        "max_steps": args.steps,
        "autostart": not args.episodes,
    }
    ctl_params = {"genome_file": str(genome_file), "lockstep": lockstep}
    rclpy.init()
    children: list[subprocess.Popen] = []
    graph = None
    try:
        if args.processes:
            children = _start_processes(sim_params, ctl_params, args.record)
        else:
            graph = _InProcessGraph(sim_params, ctl_params, args.record)
        print(
            WATCH.format(
                domain=os.environ.get("ROS_DOMAIN_ID", "0"),
                discovery=os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE", "SUBNET"),
                recorder=", /tmaze_recorder" if args.record else "",
            ),
            flush=True,
        )
        if args.episodes:
            _run_episodes(args.episodes, args.seed, args.steps)
        else:
            threading.Event().wait()  # until Ctrl-C
    except KeyboardInterrupt:
        pass
    finally:
        if graph is not None:
            graph.close()
        for child in children:
            child.terminate()
        for child in children:
            try:
                child.wait(timeout=10)
            except subprocess.TimeoutExpired:
                child.kill()
        rclpy.try_shutdown()
    return 0


def _run_episodes(n: int, seed: int, steps: int) -> None:
    from tmaze_evolver.ros_backend import RosEvaluator

    with RosEvaluator() as client:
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
        from tmaze_controller.node import ControllerNode
        from tmaze_ros.interfaces import ros
        from tmaze_sim.node import SimNode

        def params(d: dict[str, Any]) -> list[Parameter]:
            return [ros().Parameter(k, value=v) for k, v in d.items()]

        sim = SimNode(parameter_overrides=params(sim_params))
        controller = ControllerNode(parameter_overrides=params(ctl_params))
        parts: list[SimNode | ControllerNode | Recorder] = [sim, controller]
        self.closers = [sim.destroy, controller.destroy]
        self.recorder: Recorder | None = None
        if record:
            from tmaze_analysis.recorder_node import Recorder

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
        if self.recorder is not None:  # let it write what is still on its way (its thread spins)
            recorder = self.recorder
            if not settle(lambda: recorder.messages_received, lambda: time.sleep(0.05)):
                print("tmaze up: the recorder was still receiving; stopped", file=sys.stderr)
        for executor in self.executors:
            executor.shutdown()
        for thread in self.threads:
            thread.join(timeout=5)
        for close in self.closers:
            close()


def _ros_args(params: dict) -> list[str]:
    out = ["--ros-args"]
    for k, v in params.items():
        value = str(v).lower() if isinstance(v, bool) else str(v)
        out += ["-p", f"{k}:={value}"]
    return out


def _start_processes(sim_params: dict, ctl_params: dict, record: str | None) -> list:
    nodes = [("tmaze_sim.node", sim_params), ("tmaze_controller.node", ctl_params)]
    if record:
        nodes.append(("tmaze_analysis.recorder_node", {"output": record}))
    return [
        subprocess.Popen(
            [
                sys.executable,
                "-c",
                f"import sys; from {module} import main; sys.exit(main())",
                *_ros_args(params),
            ]
        )
        for module, params in nodes
    ]
