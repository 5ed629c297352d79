"""`tmaze dynamics`: whether a network can hold a state, measured on one of its own trials."""

from __future__ import annotations

import argparse

from tmaze_sim.task_config import TASK_PRESETS, TIMEOUT_STEPS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "dynamics",
        help="spectral radius, Lyapunov exponent and saturation of genomes",
        description="For each genome: the spectral radius of W_rr, the largest finite-time "
        "Lyapunov exponent per control step of eq. 1 replayed on the inputs of one of its own "
        "trials (above 0: a difference in state grows, so no state survives a lap; below 0: "
        "differences die out), and the share of unit-steps with |R| above 0.95 "
        "(tmaze_controller.dynamics).",
    )
    p.add_argument("genomes", nargs="+", help="genome files (.npy or .json)")
    p.add_argument("--seed", type=int, default=0, help="trial seed (default 0)")
    p.add_argument("--steps", type=int, default=TIMEOUT_STEPS, help=f"timeout ({TIMEOUT_STEPS})")
    p.add_argument("--task", default="paper", choices=sorted(TASK_PRESETS), help="task (paper)")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tmaze_controller.dynamics import (
        lyapunov_exponent,
        saturated_share,
        spectral_radius,
        trial_record,
    )
    from tmaze_controller.genome import load_genome
    from tmaze_sim.errors import UserError

    if args.steps < 1:
        raise UserError(f"--steps must be at least 1, got {args.steps}")
    print(f"{'genome':48s} {'rho(W_rr)':>9s} {'lyapunov':>9s} {'saturated':>9s} {'steps':>6s}")
    for path in args.genomes:
        genome = load_genome(path)
        inputs, activity = trial_record(genome, args.seed, args.steps, TASK_PRESETS[args.task])
        print(
            f"{path:48s} {spectral_radius(genome):9.2f} {lyapunov_exponent(genome, inputs):9.3f} "
            f"{saturated_share(activity):9.2f} {len(inputs):6d}",
            flush=True,
        )
    return 0
