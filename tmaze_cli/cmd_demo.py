"""`tmaze demo`: demo trials of a genome on the fast evaluator, one rosbag2 MCAP bag per trial."""

from __future__ import annotations

import argparse

from tmaze_controller.ablation import Ablation
from tmaze_sim.errors import UserError
from tmaze_sim.task_config import TIMEOUT_STEPS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="record demo trials of a genome to bags (fast evaluator)",
        description="Run N demo trials of one genome together on the fast evaluator and write "
        "each to OUT/trial_<i>/ as a rosbag2 MCAP bag with the live ROS graph's topics, on the "
        "simulation clock. Trial i has trial seed SEED*1000+i.",
    )
    p.add_argument("--genome", required=True, help="genome file (.npy or .json)")
    p.add_argument("--trials", type=int, required=True, help="number of trials (1..1000)")
    p.add_argument(
        "--steps",
        type=int,
        default=TIMEOUT_STEPS,
        help=f"timeout in control steps ({TIMEOUT_STEPS})",
    )
    p.add_argument("--seed", type=int, default=0, help="demo seed (default 0)")
    p.add_argument(
        "--ablation",
        default=Ablation.NONE.value,
        choices=[a.value for a in Ablation],
        help="shuffle a sensor group or weight matrix at every step (default none)",
    )
    p.add_argument("--agent", help="agent name stored in the bags (default: from the file name)")
    p.add_argument("--out", required=True, help="directory for the trial bags")
    p.add_argument("--overwrite", action="store_true", help="replace existing trial bags")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tmaze_analysis.bag import BagError
    from tmaze_study.demo import record_demo

    try:
        summary = record_demo(
            args.genome,
            args.trials,
            args.out,
            max_steps=args.steps,
            seed=args.seed,
            ablation=args.ablation,
            agent=args.agent,
            overwrite=args.overwrite,
            progress=not args.quiet,
        )
    except BagError as exc:
        # main reports ValueErrors as one-line errors; a BagError already names the file
        raise UserError(str(exc)) from exc
    for i, (bag, o) in enumerate(zip(summary.bags, summary.outcomes, strict=True)):
        seq = ",".join(map(str, o.reward_sequence)) or "-"
        print(
            f"trial {i:3d} seed {o.seed:6d}  fitness {o.fitness:5.2f}  "
            f"steps {o.steps:5d}  rewards {seq:12s} {bag}"
        )
    print(
        f"recorded {summary.steps_recorded} control steps in {len(summary.bags)} bags in "
        f"{summary.simulate_s + summary.write_s:.1f} s: {summary.steps_per_s:.0f} steps/s "
        f"(simulation {summary.simulate_s:.1f} s, writing {summary.write_s:.1f} s)"
    )
    return 0
