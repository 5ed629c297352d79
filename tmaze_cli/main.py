"""The `tmaze` command line: one subcommand per job (SPEC 10).

Each subcommand lives in its own module `tmaze_cli/cmd_<name>.py` with
`register(subparsers)`, which adds its parser and sets `func`; `COMMANDS` lists them in the
order `tmaze --help` shows. Heavy imports happen inside the commands, so `--help` is instant.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from .rosenv import apply_defaults

COMMANDS = (
    "reproduce",
    "evolve",
    "demo",
    "ablate",
    "analyze",
    "trial",
    "up",
    "bench",
    "maze",
    "doctor",
)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="tmaze",
        description="Evolve recurrent-network e-puck controllers in a triple T-maze and "
        "analyse how they remember.",
    )
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name in COMMANDS:
        importlib.import_module(f"tmaze_cli.cmd_{name}").register(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    apply_defaults()
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args) or 0)
    except (FileNotFoundError, FileExistsError, ValueError) as exc:
        print(f"tmaze {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"tmaze {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
