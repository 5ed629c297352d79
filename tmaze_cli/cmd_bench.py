"""`tmaze bench`: performance figures (docs/design.md §12), in under a minute."""

import argparse
import json


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("bench", help="measure the fast evaluator, physics and the ROS loop")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--no-ros", action="store_true", help="skip the ROS closed-loop figure")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tmaze_evolver.bench import run_bench

    if args.no_ros:
        result = run_bench()
    else:
        from tmaze_ros.ros_bench import lockstep_figures

        result = run_bench(lockstep_figures)
    if args.json:
        print(json.dumps(result, indent=2))
    else:
        for k, v in result.items():
            print(f"{k:24s} {v}")
    return 0
