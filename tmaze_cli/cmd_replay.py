"""`tmaze replay BAG`: a bag's topics and /clock into a live graph (tmaze_analysis.replay)."""

from __future__ import annotations

import argparse
from pathlib import Path

from tmaze_sim.errors import UserError

CONTROLLER_NODE = "tmaze_controller"  # tmaze_controller.node's NODE_NAME


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay",
        help="play a bag's topics and /clock into a live graph (like ros2 bag play --clock)",
        description="Publish a recorded bag's messages (all but the controller's commands and "
        "activity) at their recorded pace, and /clock from their log times, so a controller_node "
        "(use_sim_time:=true for a free-running one) runs on the recorded readings.",
    )
    p.add_argument("bags", nargs="+", metavar="BAG", help="bag directories (rosbag2, .mcap)")
    p.add_argument("--rate", type=float, default=1.0, help="times the recorded pace (1.0)")
    p.add_argument(
        "--no-clock", action="store_true", help="publish no /clock (a live simulator's runs)"
    )
    p.add_argument("--skip", nargs="+", default=[], metavar="TOPIC", help="topics not to publish")
    p.add_argument(
        "--wait",
        type=float,
        default=5.0,
        metavar="S",
        help="at most this long for discovery to match the subscribers before a bag (5 s)",
    )
    p.add_argument(
        "--delay", type=float, default=0.0, metavar="S", help="sleep this long before playing (0)"
    )
    p.add_argument(
        "--controller",
        default=CONTROLLER_NODE,
        metavar="NODE",
        help=f"the node whose ~/reset is called before each bag, in the bag's namespace unless "
        f"absolute ({CONTROLLER_NODE})",
    )
    p.add_argument(
        "--no-reset", action="store_true", help="call no controller's ~/reset before a bag"
    )
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import sys
    import threading
    import time

    for bag in args.bags:
        if not Path(bag).exists():
            raise FileNotFoundError(2, "No such file or directory", bag)
    if not args.rate > 0:
        raise UserError(f"--rate must be positive, got {args.rate}")
    if args.wait < 0 or args.delay < 0:
        raise UserError("--wait and --delay must not be negative")

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from tmaze_analysis.replay import Player, reset_controller

    rclpy.init()
    node = rclpy.create_node("tmaze_replay")
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    stop = threading.Event()

    def spin() -> None:  # serves discovery and the latched topics while the replay publishes
        while not stop.is_set():
            executor.spin_once(timeout_sec=0.1)

    spinner = threading.Thread(target=spin, daemon=True)
    spinner.start()
    try:
        time.sleep(args.delay)  # as ros2 bag play's --delay
        for bag in args.bags:
            player = Player(node, bag, skip=args.skip)
            unheard = player.wait_for_subscribers(args.wait)
            if len(unheard) == len(player.publishers):
                print(
                    f"{bag}: nothing subscribes to its topics yet; playing anyway", file=sys.stderr
                )
            if not args.no_reset:
                service = _reset_service(args.controller, player.namespace)
                problem = reset_controller(node, service, args.wait)
                if problem:
                    print(f"{bag}: controller not reset ({problem})", file=sys.stderr)
            counts = player.play(rate=args.rate, clock=not args.no_clock, stop=stop)
            player.wait_for_delivery(args.wait)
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
