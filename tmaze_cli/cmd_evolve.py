"""`tmaze evolve`: evolve controllers (docs/design.md §7) in-process or on the Ray back-end."""

from __future__ import annotations

import argparse
import importlib.util
import sys
from dataclasses import replace

from tmaze_evolver.run import PRESETS, EvolutionConfig, RunSummary

# Command-line flag -> EvolutionConfig field, for the overrides applied on top of the preset.
_OVERRIDES = {
    "runs": "runs",
    "generations": "generations",
    "population": "population",
    "trials": "trials",
    "steps": "max_steps",
    "seed": "seed",
}
_RAY_ONLY = ("ray_address", "chunk_size", "parallel_runs")


def register(sub: argparse._SubParsersAction) -> None:
    e = sub.add_parser(
        "evolve",
        help="evolve controllers into --out DIR (one folder per run)",
        description="Run the genetic algorithm: a preset, with any of its numbers overridden. "
        "Each run writes config.json, generations.csv, a checkpoint per generation and the best "
        "genome; SIGINT/SIGTERM stop at a checkpoint, --resume continues from it.",
    )
    e.add_argument("--preset", choices=list(PRESETS), default="quick", help="(default quick)")
    e.add_argument("--runs", type=int, help="independent runs")
    e.add_argument("--generations", type=int, help="generations per run")
    e.add_argument("--population", type=int, help="genomes per generation")
    e.add_argument("--trials", type=int, help="trials per genome")
    e.add_argument("--steps", type=int, help="control steps per trial at most")
    e.add_argument("--seed", type=int, help="base seed (each run's seed derives from it)")
    e.add_argument("--out", required=True, help="output directory")
    e.add_argument("--resume", action="store_true", help="continue from the last checkpoints")
    e.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="local: the fast evaluator in this process; ray: chunks of each generation on Ray "
        "workers (default local)",
    )
    e.add_argument(
        "--ray-address",
        help="Ray cluster to use (e.g. HEAD:6379); default: a private local instance",
    )
    e.add_argument(
        "--threads",
        type=int,
        help="cores per evaluator: local, all (0) by default; ray, per worker task (default 1)",
    )
    e.add_argument("--chunk-size", type=int, help="ray: genomes per task (default: even split)")
    e.add_argument(
        "--parallel-runs",
        type=int,
        help="ray: runs evolved at once, sharing the workers (default: all of them)",
    )
    e.set_defaults(func=run)


def configuration(args: argparse.Namespace) -> EvolutionConfig:
    """The preset with the flags given on the command line applied on top."""
    overrides = {
        field: getattr(args, flag)
        for flag, field in _OVERRIDES.items()
        if getattr(args, flag) is not None
    }
    return replace(PRESETS[args.preset], **overrides)


def run(args: argparse.Namespace) -> int:
    if args.backend != "ray":
        given = [f"--{n.replace('_', '-')}" for n in _RAY_ONLY if getattr(args, n) is not None]
        if given:
            raise ValueError(f"{', '.join(given)} only apply to --backend ray")
    config = configuration(args)
    settings = " ".join(f"{k}={v}" for k, v in config.to_dict().items())
    print(
        f"Configuration (preset {args.preset}, backend {args.backend}): {settings}", file=sys.stderr
    )
    # run_evolution / run_evolution_concurrently print the estimated duration before starting.
    if args.backend == "local":
        from tmaze_evolver.fast import FastEvaluator
        from tmaze_evolver.run import run_evolution

        evaluator = FastEvaluator(nthread=0 if args.threads is None else args.threads)
        summaries = run_evolution(config, args.out, evaluator, resume=args.resume)
    else:
        if importlib.util.find_spec("ray") is None:
            raise ValueError("--backend ray needs Ray, an optional extra: pip install '.[ray]'")
        from tmaze_evolver.ray_backend import RayEvaluator, run_evolution_concurrently

        with RayEvaluator(
            address=args.ray_address,
            chunk_size=args.chunk_size,
            threads_per_worker=1 if args.threads is None else args.threads,
        ) as evaluator:
            summaries = run_evolution_concurrently(
                config, args.out, evaluator, resume=args.resume, parallel_runs=args.parallel_runs
            )
    _print_summaries(summaries)
    finished = len(summaries) == config.runs and all(s.completed for s in summaries)
    # 130, as for SIGINT: the only way a study ends unfinished here is a stop signal.
    return 0 if finished else 130


def _print_summaries(summaries: list[RunSummary]) -> None:
    for s in summaries:
        state = "done" if s.completed else "stopped"
        best = (
            "none"
            if s.best_fitness is None
            else f"{s.best_fitness:.4f} (generation {s.best_generation})"
        )
        print(
            f"run {s.run_index}: {state} after {s.generations_done} generations, "
            f"best {best}, in {s.run_dir}"
        )
