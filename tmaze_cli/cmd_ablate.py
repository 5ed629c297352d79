"""`tmaze ablate`: every ablation condition of docs/design.md §6.6 per agent (the paper's Table 1
and two of ours), tested as in docs/design.md §10.7."""

from __future__ import annotations

import argparse
from pathlib import Path

from tmaze_sim.task_config import TIMEOUT_STEPS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "ablate",
        help="ablation study of evolved genomes (Wilcoxon table like the paper's Table 1)",
        description="Run every genome on the same trials (trial seeds SEED*1000+i) with no "
        "ablation and with each sensor group or weight matrix shuffled at every step; write "
        "per-trial values and the rank-sum table against no ablation, pooled and per agent.",
    )
    p.add_argument("--genome", nargs="+", required=True, help="genome files (.npy or .json)")
    p.add_argument("--trials", type=int, required=True, help="trials per agent and condition")
    p.add_argument(
        "--steps",
        type=int,
        default=TIMEOUT_STEPS,
        help=f"timeout in control steps ({TIMEOUT_STEPS})",
    )
    p.add_argument("--seed", type=int, default=0, help="trial and ablation seed (default 0)")
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument("--overwrite", action="store_true", help="replace an earlier ablation run")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from tmaze_analysis.ablation_stats import ablation_markdown
    from tmaze_controller.genome import load_genome
    from tmaze_study.ablation_run import (
        TRIALS_FILE,
        run_ablations,
        write_ablation_results,
    )
    from tmaze_study.demo import agent_names

    out = Path(args.out)
    if (out / TRIALS_FILE).exists() and not args.overwrite:
        raise FileExistsError(f"{out / TRIALS_FILE} exists; choose another --out or --overwrite")
    agents = agent_names(args.genome)
    genomes = np.stack([load_genome(g) for g in args.genome])
    result = run_ablations(
        genomes, agents, args.trials, args.steps, args.seed, progress=not args.quiet
    )
    write_ablation_results(result, out, args.genome)
    print(
        f"{len(agents)} agents x {args.trials} trials, pooled "
        f"({result.config['robot_steps_per_s']:.0f} robot steps/s):\n"
    )
    print(ablation_markdown(result.table()))
    print(f"per-trial values, tables (csv, json, md) and per-agent tables in {out}")
    return 0
