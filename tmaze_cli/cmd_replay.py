"""`tmaze replay BAG`: a bag's topics and /clock into a live graph (tmaze_ros.replay)."""

from __future__ import annotations

import argparse
from pathlib import Path

from tmaze_sim.errors import UserError

CONTROLLER_NODE = "tmaze_controller"  # tmaze_ros.nodes.controller_node's NODE_NAME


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
    for bag in args.bags:
        if not Path(bag).exists():
            raise FileNotFoundError(2, "No such file or directory", bag)
    if not args.rate > 0:
        raise UserError(f"--rate must be positive, got {args.rate}")
    if args.wait < 0 or args.delay < 0:
        raise UserError("--wait and --delay must not be negative")

    from rosbags.rosbag2 import ReaderError

    from tmaze_analysis.bag import BagError
    from tmaze_analysis.bag.reader import check_playable

    try:
        for bag in args.bags:  # before anything inflates a chunk, and before rclpy starts
            check_playable(bag)
    except BagError as exc:  # main reports ValueErrors as one-line errors
        raise UserError(str(exc)) from None

    from tmaze_ros.replay import replay_bags

    try:
        return replay_bags(
            args.bags,
            rate=args.rate,
            clock=not args.no_clock,
            skip=args.skip,
            wait_s=args.wait,
            delay_s=args.delay,
            controller=None if args.no_reset else args.controller,
        )
    except ReaderError as exc:  # a chunk corrupt in a way the check does not see
        which = args.bags[0] if len(args.bags) == 1 else "one of the bags"
        raise UserError(f"{which}: unreadable while playing it: {exc}") from None
