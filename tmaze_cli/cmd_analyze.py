"""`tmaze analyze`: bags -> the analyses of docs/design.md §10, figures, results.json and report.

Each BAG_OR_DIR argument is one agent: a bag (rosbag2 directory or .mcap file) or a directory of
bags (e.g. the --out of `tmaze demo`), whose episodes are that agent's trials in name order (the
first --train build the references, the rest are tested). The agent is named after the `agent`
recorded in the bags' metadata by `tmaze demo` when all its bags agree and the names of all
arguments differ, else after the argument's directory name.

Bags without task events (a real robot's) are read as one episode each, its laps, rewards and
routes reconstructed from /odom with the simulator's task rules (tmaze_analysis.bag.read_bag).
An agent with no more trials than --train (one recorded trial) gets the per-trial figures only
(tmaze_analysis.agents.trial_figures): the other analyses need trials to test.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from tmaze_sim.errors import UserError


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "analyze",
        help="analyse recorded bags: results.json, figures, report.html and report.md",
        description="Spatial decoding, trajectory coding and order effects of each agent's "
        "trials (one BAG_OR_DIR per agent), with evolution curves from run directories and the "
        "ablation table from `tmaze ablate`, every number beside the paper's.",
    )
    p.add_argument("bags", nargs="+", metavar="BAG_OR_DIR", help="one agent's bag(s) each")
    p.add_argument("--runs", nargs="+", default=[], metavar="RUN_DIR", help="evolution runs")
    p.add_argument("--ablation", metavar="DIR", help="output directory of `tmaze ablate`")
    p.add_argument(
        "--train", type=int, default=15, help="trials per agent that build the references (15)"
    )
    p.add_argument("--out", required=True, help="output directory")
    p.add_argument(
        "--namespace",
        default="",
        metavar="NS",
        help="read the topics under this ROS namespace (/robot1/odom ...), as a recorder in it "
        "records them",
    )
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tmaze_analysis.agents import (
        load_agents,
        recorded_genomes,
        recorded_task,
        too_few,
        trial_figures,
    )
    from tmaze_analysis.bag import BagError
    from tmaze_analysis.baselines import demo_settings
    from tmaze_analysis.report import analyze, print_summary
    from tmaze_study.ablation_run import read_ablation_trials, values_by_condition

    if args.train < 1:
        raise UserError(f"--train must be at least 1, got {args.train}")
    runs = [Path(r) for r in args.runs]
    for r in runs:
        if not (r / "generations.csv").is_file():
            raise FileNotFoundError(f"{r}: no generations.csv (is it a run directory of evolve?)")
    from tmaze_cli.runs import check_run_dirs

    check_run_dirs(runs, "--runs")
    ablation = values_by_condition(read_ablation_trials(args.ablation)) if args.ablation else None
    try:
        agents = load_agents(
            [Path(b) for b in args.bags], args.train, not args.quiet, args.namespace, few_ok=True
        )
    except BagError as exc:
        # main reports ValueErrors as one-line errors; a BagError already names the file
        raise UserError(str(exc)) from exc
    out = Path(args.out)
    if few := too_few(agents, args.train):
        # one recorded trial (a real robot's) still has its path and its neurons on the maze
        why = (
            f"{', '.join(few)}: {min(len(agents[a]) for a in few)} trial(s), and the decoding, "
            f"trajectory-coding and order analyses need more than --train {args.train} (those "
            "build the references, the rest are tested): per-trial figures only"
        )
        print(f"tmaze analyze: {why}", file=sys.stderr)
        results = trial_figures(agents, out, why)
        for name, trials in results["trials"].items():
            for k, t in enumerate(trials):
                fitness = "unknown" if t["fitness"] is None else f"{t['fitness']:.2f}"
                print(
                    f"{name} trial {k}: {t['steps']} steps, fitness {fitness}, rewards "
                    f"{t['rewards']}, arms {t['reward_sequence']}"
                )
        print(f"figures and results.json in {out}")
        return 0
    # the baselines run on the first agent's trial seeds at the step limit the bags record
    settings = demo_settings(agents)
    if settings is None:
        print(
            "tmaze analyze: no baselines: the bags do not record one step limit (max_steps, "
            "written by tmaze demo) or a trial seed",
            file=sys.stderr,
        )
    seeds, steps = settings or (None, None)
    results = analyze(
        agents,
        out,
        run_dirs=runs or None,
        ablation=ablation,
        n_train=args.train,
        baseline_seeds=seeds,
        baseline_steps=steps,
        genomes=recorded_genomes(agents) if settings else None,
        task=recorded_task(agents),
    )
    print_summary(results, out)
    return 0
