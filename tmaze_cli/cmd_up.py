"""`tmaze up`: bring up the ROS graph (simulator, controller, optional recorder).

In one process each node spins on a thread of its own; with `--processes` each runs as its
own process, as `ros2 run tmaze <node>` would start it. With `--episodes N` the command drives
N episodes through the graph's services (as the evolver's ROS back-end does), prints each
fitness and exits; without it the graph runs until Ctrl-C.

The graph itself, its signal handling and its closing are tmaze_ros.graph's.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tmaze_cli.task_options import add_task_arguments, task_option
from tmaze_sim.errors import UserError
from tmaze_sim.task_config import TIMEOUT_STEPS

DEFAULT_GENOME = "example_genome.json"  # an agent evolved with `tmaze evolve --preset quick`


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
    add_task_arguments(
        p, "the task's free choices the simulator and controller run (§5.2; default paper)"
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
        raise UserError(f"--episodes must be at least 1, got {args.episodes}")
    lockstep = args.realtime is None
    if args.episodes and not lockstep:
        raise UserError("--episodes drives episodes in lockstep; drop --realtime")
    if args.realtime is not None and args.realtime <= 0:
        raise UserError(f"--realtime must be positive, got {args.realtime}")
    task_option(args)  # a bad --set is refused here, not by the nodes

    from tmaze_ros.graph import bring_up

    return bring_up(
        genome_file,
        lockstep=lockstep,
        realtime=args.realtime,
        record=args.record,
        episodes=args.episodes,
        seed=args.seed,
        steps=args.steps,
        processes=args.processes,
        task=args.task or "paper",
        settings=args.settings,
    )
