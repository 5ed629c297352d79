"""`tmaze replay BAG`: a bag's topics and /clock into a live graph (tmaze_analysis.replay)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay",
        help="play a bag's topics and /clock into a live graph (like ros2 bag play --clock)",
        description="Publish a recorded bag's messages (all but the controller's commands and "
        "activity) at their recorded pace, and /clock from their log times, so a controller_node "
        "(use_sim_time:=true for a free-running one) runs on the recorded readings.",
    )
    p.add_argument("bag", help="bag directory (rosbag2, .mcap)")
    p.add_argument("--rate", type=float, default=1.0, help="times the recorded pace (1.0)")
    p.add_argument(
        "--no-clock", action="store_true", help="publish no /clock (a live simulator's runs)"
    )
    p.add_argument("--skip", nargs="+", default=[], metavar="TOPIC", help="topics not to publish")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import threading
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    from tmaze_analysis.replay import Player

    if not Path(args.bag).exists():
        raise FileNotFoundError(2, "No such file or directory", args.bag)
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
        player = Player(node, args.bag, skip=args.skip)
        time.sleep(max(args.delay, 0.0))  # discovery, as ros2 bag play's --delay
        counts = player.play(rate=args.rate, clock=not args.no_clock, stop=stop)
    finally:
        stop.set()
        spinner.join()
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    print(f"replayed {sum(counts.values())} messages on {len(counts)} topics from {args.bag}")
    return 0
