"""`tmaze reproduce`: evolution, best agents, demo bags, ablations and the report, resumable."""

import argparse
from dataclasses import replace
from pathlib import Path

from tmaze_sim.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    from tmaze_cli.task_options import add_task_arguments
    from tmaze_evolver.config import add_override_arguments
    from tmaze_study.study import STUDY_OVERRIDES, STUDY_PRESETS

    p = sub.add_parser(
        "reproduce",
        help="the whole study end to end (the main job)",
        description="Evolve, pick each run's best agent, record 20 demo trials per agent, run the "
        "ablation study and write the report. A rerun with the same options skips the stages "
        "that are done and continues the one that is not.",
    )
    p.add_argument(
        "--preset",
        choices=list(STUDY_PRESETS),
        default="quick",
        help="smoke (< 1 min), quick (about 12 min on 2 cores), paper (the full protocol: hours)",
    )
    p.add_argument("--out", required=True, help="study directory")
    add_override_arguments(p, STUDY_OVERRIDES)  # the evolution preset's, as tmaze evolve's
    p.add_argument(
        "--agents",
        help="a directory of bundled runs (run_<k>/ with agent_genome.json or best_genome.json "
        "and generations.csv, e.g. config/agents/paper): skip evolution, start from their agents",
    )
    add_task_arguments(
        p,
        "the task's free choices (default paper; with --agents, the one they were evolved in, "
        "which a different --task or --set is refused against)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="demo seed: the demo, baseline and twin trials have trial seeds SEED*1000+i "
        "(default 0); another seed gives the agents' study on trials never used before",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tmaze_evolver.config import overrides_given
    from tmaze_study.study import Study, study_for

    study = study_for(
        args.preset,
        agents=args.agents,
        task=args.task,
        settings=args.settings,
        **overrides_given(args),
    )
    if args.seed < 0:
        raise UserError(f"--seed must be >= 0, got {args.seed}")
    study = replace(study, seed=args.seed)
    if args.agents:
        from tmaze_cli.runs import check_run_dirs
        from tmaze_study.study import bundled_runs

        check_run_dirs(bundled_runs(args.agents), "--agents:")
    return Study(study, Path(args.out), progress=not args.quiet).run()
