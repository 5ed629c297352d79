"""`tmaze trial`: one trial of the oracle or of an evolved genome."""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING, Any

import numpy as np

from tmaze_cli.task_options import add_task_arguments, task_option
from tmaze_sim.task_config import TASK_PRESETS, TIMEOUT_STEPS, TaskConfig

if TYPE_CHECKING:  # the simulator compiles kernels: not on `tmaze --help`'s import path
    from tmaze_sim.rollout import Policy
from tmaze_sim.errors import UserError


def make_policy(
    route: list[int] | None, genome: str | None, task: TaskConfig, n: int = 1
) -> Policy:
    """The oracle on `route` (with the robot's reflex), or the RNN controller with the genome in
    file `genome`, with the reflex of `task`."""
    from tmaze_controller.policy import RNNPolicy, WithReflex
    from tmaze_sim.oracle import OraclePolicy

    if route is not None:
        return WithReflex(OraclePolicy([route] * n), n, task)
    from tmaze_controller.genome import load_genome

    if genome is None:
        raise UserError("a trial needs an oracle route or a genome file")
    return RNNPolicy(np.repeat(load_genome(genome)[None], n, axis=0), task=task)


def run_trial(
    policy: list[int] | None = None,
    genome: str | None = None,
    seed: int = 0,
    steps: int = TIMEOUT_STEPS,
    task: TaskConfig = TASK_PRESETS["paper"],
) -> dict[str, Any]:
    """Outcome of one trial (`TrialOutcome.to_dict`) in `task`, with the policy named first."""
    if steps < 1:
        raise UserError(f"--steps must be at least 1, got {steps}")
    from tmaze_sim.batch import BatchSimulator
    from tmaze_sim.rollout import run_trials

    # a bad genome file is refused before anything compiles
    chosen = make_policy(policy, genome, task)
    sim = BatchSimulator(1, max_steps=steps, nthread=1, task=task)
    outcome = run_trials(sim, chosen, np.array([seed]))[0]
    name = f"route:{','.join(map(str, policy))}" if policy is not None else f"genome:{genome}"
    return {"policy": name, **outcome.to_dict()}


def _route(text: str) -> list[int]:
    kind, _, arms = text.partition(":")
    if kind != "route" or not arms:
        raise argparse.ArgumentTypeError(f"policy must look like route:1,4,3,2, got {text!r}")
    try:
        return [int(a) for a in arms.split(",")]
    except ValueError as exc:
        raise argparse.ArgumentTypeError(f"bad arm list in {text!r}") from exc


def register(sub: argparse._SubParsersAction) -> None:
    t = sub.add_parser("trial", help="run one trial and report its outcome")
    src = t.add_mutually_exclusive_group(required=True)
    src.add_argument("--policy", type=_route, help="oracle route, e.g. route:1,4,3,2")
    src.add_argument("--genome", help="genome file (.npy or .json)")
    t.add_argument("--seed", type=int, default=0, help="trial seed (default 0)")
    t.add_argument(
        "--steps",
        type=int,
        default=TIMEOUT_STEPS,
        help=f"timeout in control steps ({TIMEOUT_STEPS})",
    )
    add_task_arguments(t, "the task's free choices (docs/design.md §5.2; default paper)")
    t.add_argument("--json", action="store_true", help="print one JSON object")
    t.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    result = run_trial(
        policy=args.policy,
        genome=args.genome,
        seed=args.seed,
        steps=args.steps,
        task=task_option(args),
    )
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:18s} {v}")
    return 0
