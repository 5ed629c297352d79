"""`tmaze evolve`: evolve controllers (docs/design.md §7) in-process or on the Ray back-end."""

from __future__ import annotations

import argparse
import importlib.util
import sys
from dataclasses import replace

from tmaze_cli.task_options import add_task_arguments, task_option
from tmaze_evolver.config import (
    BACKENDS,
    PRESETS,
    EvolutionConfig,
    add_override_arguments,
    backend_name,
    evolution_config,
    overrides_given,
    strategy_knobs,
    with_strategy,
)
from tmaze_evolver.run import RunSummary
from tmaze_evolver.strategy import DEFAULT_STRATEGY, STRATEGIES
from tmaze_sim.errors import UserError

_BACKENDS = ("fast", "ray")  # of tmaze_evolver.config.BACKENDS, the ones this command offers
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
    add_task_arguments(
        e, "the task's free choices (docs/design.md §5.2; default paper, the bundled agents')"
    )
    add_override_arguments(e)
    e.add_argument("--out", required=True, help="output directory")
    e.add_argument("--resume", action="store_true", help="continue from the last checkpoints")
    e.add_argument(
        "--backend",
        choices=_BACKENDS,
        default=_BACKENDS[0],
        help="; ".join(f"{n}: {BACKENDS[n]}" for n in _BACKENDS) + f" (default {_BACKENDS[0]})",
    )
    e.add_argument(
        "--ray-address",
        help="Ray cluster to use (e.g. HEAD:6379); default: a private local instance",
    )
    e.add_argument(
        "--threads",
        type=int,
        help="cores per evaluator: fast, all (0) by default; ray, per worker task (default 1)",
    )
    e.add_argument(
        "--init-from",
        metavar="GENOME|RUN_DIR",
        help="breed the first population from this genome (a run directory: its agent), "
        "itself and mutants of it, instead of random genomes",
    )
    e.add_argument(
        "--strategy",
        choices=list(STRATEGIES),
        help="; ".join(f"{n}: {entry.summary}" for n, entry in STRATEGIES.items())
        + f" (default {DEFAULT_STRATEGY}; docs/design.md §7.1)",
    )
    e.add_argument(
        "--strategy-set",
        action="append",
        default=[],
        dest="strategy_settings",
        metavar="KEY=VALUE",
        help="one of the strategy's settings (repeatable): "
        + "; ".join(f"{n}: {', '.join(strategy_knobs(n))}" for n in STRATEGIES),
    )
    e.add_argument("--chunk-size", type=int, help="ray: genomes per task (default: even split)")
    e.add_argument(
        "--parallel-runs",
        type=int,
        help="ray: runs evolved at once, sharing the workers (default: all of them)",
    )
    e.set_defaults(func=run)


def configuration(args: argparse.Namespace) -> EvolutionConfig:
    """The preset with the flags given on the command line applied on top, in the task that
    --task and --set make."""
    config = evolution_config(args.preset, overrides_given(args))
    config = replace(config, task=task_option(args))
    config = with_strategy(config, args.strategy, args.strategy_settings)
    if getattr(args, "init_from", None):
        from tmaze_evolver.run import init_source

        path, sha256 = init_source(args.init_from)
        config = replace(config, init_from=path, init_sha256=sha256)
    return config


_SECTIONS = (
    "ga",
    "task",
    "init_sha256",
    "strategy_settings",
)  # printed by section, or too long to read


def _settings(config: EvolutionConfig) -> str:
    """'runs=1 ... ga.population=30 ...': every field, the GA's under its section."""
    return " ".join(
        f"{k}={v}"
        for k, v in [
            *((k, v) for k, v in config.to_dict().items() if k not in _SECTIONS),
            *((f"ga.{k}", v) for k, v in config.ga.to_dict().items()),
            *((f"task.{k}", v) for k, v in config.task.to_dict().items()),
            *((f"strategy.{k}", v) for k, v in config.strategy_settings.items()),
        ]
    )


def run(args: argparse.Namespace) -> int:
    backend = backend_name(args.backend, _BACKENDS)
    if backend != "ray":
        given = [f"--{n.replace('_', '-')}" for n in _RAY_ONLY if getattr(args, n) is not None]
        if given:
            raise UserError(f"{', '.join(given)} only apply to --backend ray")
    config = configuration(args)
    print(
        f"Configuration (preset {args.preset}, backend {backend}): {_settings(config)}",
        file=sys.stderr,
    )
    from tmaze_evolver.run import run_evolution  # prints the estimated duration before starting

    if backend == "fast":
        from tmaze_evolver.fast import FastEvaluator

        evaluator = FastEvaluator(
            nthread=0 if args.threads is None else args.threads, task=config.task
        )
        summaries = run_evolution(config, args.out, evaluator, resume=args.resume)
    else:
        if importlib.util.find_spec("ray") is None:
            raise UserError("--backend ray needs Ray, an optional extra: pip install '.[ray]'")
        from tmaze_evolver.ray_backend import RayEvaluator

        with RayEvaluator(
            address=args.ray_address,
            chunk_size=args.chunk_size,
            threads_per_worker=1 if args.threads is None else args.threads,
            task=config.task,
        ) as ray_evaluator:
            summaries = run_evolution(
                config,
                args.out,
                ray_evaluator,
                resume=args.resume,
                parallel_runs=args.parallel_runs or config.runs,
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
