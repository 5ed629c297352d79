"""The `tmaze` command line: one subcommand per job (SPEC 10)."""

from __future__ import annotations

import argparse
import json
import sys

from .rosenv import apply_defaults


def _route(text: str) -> list[int]:
    kind, _, arms = text.partition(":")
    if kind != "route" or not arms:
        raise argparse.ArgumentTypeError(f"policy must look like route:1,4,3,2, got {text!r}")
    try:
        return [int(a) for a in arms.split(",")]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"bad arm list in {text!r}") from exc


def cmd_doctor(args: argparse.Namespace) -> int:
    from .doctor import run_doctor

    return run_doctor()


def cmd_trial(args: argparse.Namespace) -> int:
    from .trial import run_trial

    result = run_trial(policy=args.policy, genome=args.genome, seed=args.seed, steps=args.steps)
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:18s} {v}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="tmaze", description=__doc__)
    sub = p.add_subparsers(dest="command", required=True)

    d = sub.add_parser("doctor", help="check that this machine can run tmaze")
    d.set_defaults(func=cmd_doctor)

    t = sub.add_parser("trial", help="run one trial and report its outcome")
    src = t.add_mutually_exclusive_group(required=True)
    src.add_argument("--policy", type=_route, help="oracle route, e.g. route:1,4,3,2")
    src.add_argument("--genome", help="genome file (.npy or .json)")
    t.add_argument("--seed", type=int, default=0, help="trial seed (default 0)")
    t.add_argument("--steps", type=int, default=5000, help="timeout in control steps")
    t.add_argument("--json", action="store_true", help="print one JSON object")
    t.set_defaults(func=cmd_trial)
    return p


def main(argv: list[str] | None = None) -> int:
    apply_defaults()
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (FileNotFoundError, ValueError) as exc:
        print(f"tmaze {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tmaze {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
