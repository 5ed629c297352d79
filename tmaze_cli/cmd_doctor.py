"""`tmaze doctor`: check that this machine can run tmaze."""

import argparse


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser("doctor", help="check that this machine can run tmaze (one line a check)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tmaze_ros.doctor import run_doctor

    return run_doctor()
