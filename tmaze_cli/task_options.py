"""`--set KNOB=VALUE`, the task's knobs on the command line (docs/design.md §5.2), as `tmaze
evolve`, `reproduce`, `sweep`, `trial` and `up` take them: the knobs are `TaskConfig`'s fields,
each value parsed by its field's type (`tmaze_sim.task_config.parse_settings`), on top of the
task `--task` names."""

from __future__ import annotations

import argparse

from tmaze_sim.task_config import KNOBS, TASK_PRESETS, TaskConfig, task_with_settings


def add_task_arguments(parser: argparse.ArgumentParser, task_help: str | None = None) -> None:
    """`--task PRESET` (with `task_help`; None: no such option) and `--set KNOB=VALUE`."""
    if task_help is not None:
        parser.add_argument("--task", choices=list(TASK_PRESETS), help=task_help)
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        dest="settings",
        metavar="KNOB=VALUE",
        help="set one of the task's knobs on top of the task (repeatable); the knobs: "
        + ", ".join(KNOBS),
    )


def task_option(args: argparse.Namespace, preset: str = "paper") -> TaskConfig:
    """The task the command line asks for: `--task` (or `preset` where it is not given) with
    every `--set` applied; a UserError, which the command reports in one line, for a bad one."""
    return task_with_settings(TASK_PRESETS[getattr(args, "task", None) or preset], args.settings)
