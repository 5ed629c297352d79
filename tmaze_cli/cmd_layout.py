"""`tmaze layout`: a Foxglove layout for one robot's topics (tmaze_analysis.foxglove)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "layout",
        help="write a Foxglove layout for a namespace's topics or a bag's (Import layout)",
        description="Foxglove's panels name absolute topics: this writes the layout of "
        "config/foxglove_layout.json for the robot in a namespace, or for the robot a bag "
        "recorded (its namespace and camera topic).",
    )
    which = p.add_mutually_exclusive_group()
    which.add_argument("--namespace", default="", metavar="NS", help="the robot's (e.g. /robot1)")
    which.add_argument("--bag", type=Path, metavar="BAG", help="the robot a bag recorded")
    p.add_argument("--out", type=Path, metavar="FILE", help="write here (default: print it)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tmaze_analysis.foxglove import bag_layout, foxglove_layout

    if args.bag is not None:
        if not args.bag.exists():
            raise FileNotFoundError(2, "No such file or directory", str(args.bag))
        layout = bag_layout(args.bag)
    else:
        layout = foxglove_layout(args.namespace)
    text = json.dumps(layout, indent=2) + "\n"
    if args.out is None:
        print(text, end="")
    else:
        args.out.write_text(text)
        print(f"wrote {args.out} (Foxglove: Layouts, Import from file)")
    return 0
