"""`tmaze construct`: the hand-wired memory network of the paper's shape, its drive settings
chosen on tuning seeds, written as a bundled run (tmaze_study.construct)."""

from __future__ import annotations

import argparse

from tmaze_sim.errors import UserError
from tmaze_sim.task_config import TASK_PRESETS, TIMEOUT_STEPS


def float_list(text: str) -> tuple[float, ...]:
    """'50,60,70' -> (50.0, 60.0, 70.0); argparse reports a ValueError as a usage error."""
    return tuple(float(v) for v in text.split(","))


def register(sub: argparse._SubParsersAction) -> None:
    from tmaze_study.construct import DEFAULT_GRID

    p = sub.add_parser(
        "construct",
        help="build the hand-wired memory network (the positive control) as a bundled run",
        description="Wire the 91-50-2 network of tmaze_controller.circuit (a lap counter of "
        "latches that turns at each junction by the arms' order), score each grid cell of its "
        "steering and turning gains on tuning seeds, keep the cell whose neighbourhood scores "
        "best, validate it on fresh seeds, and write OUT as a bundled run (agent_genome.json, "
        "config.json, construction.csv, validation.json, provenance.json). Each cell is saved "
        "in OUT/cells/ as it ends: a rerun resumes.",
    )
    p.add_argument("--out", required=True, help="run directory to write (e.g. .../run_0)")
    for name, values in DEFAULT_GRID.items():
        p.add_argument(
            f"--{name}",
            type=float_list,
            default=values,
            help=f"grid values of the circuit's {name}, comma separated "
            f"(default {','.join(f'{v:g}' for v in values)})",
        )
    p.add_argument("--trials", type=int, default=40, help="tuning trials per cell (default 40)")
    p.add_argument(
        "--validation-trials", type=int, default=20, help="validation trials (default 20)"
    )
    p.add_argument(
        "--steps", type=int, default=TIMEOUT_STEPS, help=f"trial timeout ({TIMEOUT_STEPS})"
    )
    p.add_argument("--seed", type=int, default=0, help="seed of the tuning and validation seeds")
    p.add_argument(
        "--task", default="paper", choices=sorted(TASK_PRESETS), help="task preset (paper)"
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tmaze_study.construct import DEFAULT_GRID, construct

    if args.trials < 1 or args.validation_trials < 1 or args.steps < 1:
        raise UserError("--trials, --validation-trials and --steps must be at least 1")
    grid = {name: getattr(args, name) for name in DEFAULT_GRID}
    out = construct(
        args.out,
        grid=grid,
        tuning_trials=args.trials,
        validation_trials=args.validation_trials,
        max_steps=args.steps,
        seed=args.seed,
        task=TASK_PRESETS[args.task],
        progress=not args.quiet,
        command=" ".join(
            [
                "tmaze construct --out DIR",
                *(f"--{n} {','.join(f'{v:g}' for v in g)}" for n, g in grid.items()),
                f"--trials {args.trials} --validation-trials {args.validation_trials}",
                f"--steps {args.steps} --seed {args.seed} --task {args.task}",
            ]
        ),
    )
    from tmaze_evolver.checkpoint import read_json

    config, validation = read_json(out / "config.json"), read_json(out / "validation.json")
    print(
        f"construct: {out}: cell {config['chosen_cell']} "
        f"(tuning mean {validation['tuning_fitness_mean']:.3f} on {args.trials} trials), "
        f"validation mean {validation['validation_fitness_mean']:.3f} on "
        f"{args.validation_trials} fresh trials; genome {out / 'agent_genome.json'}"
    )
    return 0
