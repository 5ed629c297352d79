"""`tmaze sweep`: perfect memory, memoryless choice and the blind robot across a grid of the
task's free choices (tmaze_study.sweep), resumable."""

import argparse

from tmaze_cli.task_options import add_task_arguments, task_option
from tmaze_sim.errors import UserError
from tmaze_sim.task_config import DOOR_SETS, HOME_RULES, KNOBS


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "sweep",
        help="what memory is worth across a grid of the task's free choices",
        description="For every cell of a grid of task knobs x seeds: the oracle with perfect "
        "memory, the oracle choosing without memory and the blind robot (no network, best "
        "constant speed), and memory_worth, perfect less the better of the other two; with "
        "--evolve, an evolution at the preset's budget per cell and its agent against its "
        "state-reset twin. Writes OUT/table.csv, table.json and memory_worth.png; a rerun "
        "skips the cells that are done.",
        epilog=f"knobs: {', '.join(KNOBS)} (docs/design.md §5.2); door_set takes "
        f"{', '.join(DOOR_SETS)}, home_rule {', '.join(HOME_RULES)}. "
        "Example: tmaze sweep --grid door_set=full,paper --grid home_rule=drive_on,redraw "
        "--out sweep-doors",
    )
    p.add_argument(
        "--grid",
        action="append",
        default=[],
        metavar="KNOB=V1,V2",
        help="a task knob and its values (repeat for more knobs; none: the --set task alone)",
    )
    p.add_argument(
        "--seeds",
        default="0",
        help="comma-separated seeds: trial seeds seed*1000+i, and the evolution seed (default 0)",
    )
    p.add_argument("--trials", type=int, default=20, help="trials per control and cell (20)")
    p.add_argument(
        "--preset",
        default="quick",
        help="evolution preset whose trial timeout (and, with --evolve, budget) a cell uses: "
        "smoke, quick or paper (default quick: 5000-step trials)",
    )
    p.add_argument("--evolve", action="store_true", help="also evolve an agent in every cell")
    add_task_arguments(p)  # --set: the base task of every cell, the grid's knobs on top
    p.add_argument("--out", required=True, help="sweep directory")
    p.add_argument("--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from tmaze_study.sweep import Sweep, parse_grid, run_sweep

    try:
        seeds = tuple(int(s) for s in args.seeds.split(","))
    except ValueError:
        raise UserError(f"--seeds {args.seeds!r}: expected integers, e.g. 0,1,2") from None
    task = task_option(args)
    sweep = Sweep(parse_grid(args.grid), seeds, args.trials, args.preset, args.evolve, task)
    rows = run_sweep(sweep, args.out, progress=not args.quiet)
    base = " ".join(f"{k}={v}" for k, v in task.changed().items()) or "paper task"
    for r in rows:
        knobs = " ".join(f"{k}={v}" for k, v in r["knobs"].items()) or base
        print(
            f"{knobs} seed {r['seed']}: perfect {r['perfect']:.2f}, memoryless "
            f"{r['memoryless']:.2f}, blind {r['blind']:.2f} ({r['blind_speed']:g} rad/s), "
            f"memory worth {r['memory_worth']:.2f}"
        )
    print(f"table: {args.out}/table.csv, figure: {args.out}/memory_worth.png")
    return 0
