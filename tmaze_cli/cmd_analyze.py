"""`tmaze analyze`: bags -> the analyses of docs/design.md §10, figures, results.json and report.

Each BAG_OR_DIR argument is one agent: a bag (rosbag2 directory or .mcap file) or a directory of
bags (e.g. the --out of `tmaze demo`), whose episodes are that agent's trials in name order (the
first --train build the references, the rest are tested). The agent is named after the `agent`
recorded in the bags' metadata by `tmaze demo` when all its bags agree and the names of all
arguments differ, else after the argument's directory name.

Bags without task events (a real robot's) are read as one episode each, its laps, rewards and
routes reconstructed from /odom with the simulator's task rules (tmaze_analysis.bag.read_bag).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from tmaze_analysis.records import TrialArrays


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


def bag_paths(path: Path) -> list[Path]:
    """The bags an argument names: itself if it is a bag (a .mcap file, or a directory with
    metadata.yaml or .mcap files), else its subdirectories that are bags, in name order."""
    from tmaze_analysis.bag import METADATA_FILE, BagError

    def is_bag(p: Path) -> bool:
        if p.is_file():
            return p.suffix == ".mcap"
        return p.is_dir() and ((p / METADATA_FILE).exists() or any(p.glob("*.mcap")))

    if is_bag(path):
        return [path]
    if not path.is_dir():
        raise BagError(f"{path}: no such bag or directory")
    bags = [d for d in sorted(path.iterdir()) if d.is_dir() and is_bag(d)]
    if not bags:
        raise BagError(f"{path}: neither a bag nor a directory of bags")
    return bags


def agent_name(path: Path, trials: Sequence[TrialArrays]) -> str | None:
    """The agent recorded in the bags' metadata when they all name the same one."""
    names = {str(t.metadata.get("agent")) for t in trials if t.metadata.get("agent") is not None}
    if len(names) > 1:
        print(
            f"tmaze analyze: {path} holds bags of agents {sorted(names)}; analysed as one agent",
            file=sys.stderr,
        )
    return names.pop() if len(names) == 1 and all("agent" in t.metadata for t in trials) else None


def load_agents(
    paths: Sequence[Path], n_train: int, progress: bool = True, namespace: str = ""
) -> dict[str, list[TrialArrays]]:
    """{agent: trials} of each argument's bags (see the module docstring; their topics under
    `namespace`), checked."""
    from tqdm import tqdm

    from tmaze_analysis.bag import read_bag

    listed = [(p, bag_paths(p)) for p in paths]
    bar = tqdm(
        total=sum(len(b) for _, b in listed), desc="reading bags", unit="bag", disable=not progress
    )
    loaded: list[tuple[Path, list[TrialArrays]]] = []
    with bar:
        for path, bags in listed:
            trials = []
            for bag in bags:
                trials.extend(read_bag(bag, namespace=namespace))
                bar.update(1)
            loaded.append((path, trials))
    named = [agent_name(p, trials) for p, trials in loaded]
    if None in named or len(set(named)) < len(named):
        named = [p.resolve().name for p, _ in loaded]
    if len(set(named)) < len(named):
        raise ValueError(f"agents need distinct directory names, got {named}")
    agents = {}
    for name, (path, trials) in zip(named, loaded, strict=True):
        if len(trials) <= n_train:
            raise ValueError(
                f"{path}: {len(trials)} trials; agent {name!r} needs more than --train "
                f"{n_train} (those build the references, the rest are tested)"
            )
        if incomplete := sum(not t.complete for t in trials):
            print(
                f"tmaze analyze: {path}: {incomplete} of {len(trials)} trials have no "
                "episode_end (cut short); their fitness is unknown",
                file=sys.stderr,
            )
        agents[name] = trials
    return agents


def run(args: argparse.Namespace) -> int:
    from tmaze_analysis.ablation_run import read_ablation_trials, values_by_condition
    from tmaze_analysis.bag import BagError
    from tmaze_analysis.baselines import demo_settings
    from tmaze_analysis.report import analyze

    if args.train < 1:
        raise ValueError(f"--train must be at least 1, got {args.train}")
    runs = [Path(r) for r in args.runs]
    for r in runs:
        if not (r / "generations.csv").is_file():
            raise FileNotFoundError(f"{r}: no generations.csv (is it a run directory of evolve?)")
    ablation = values_by_condition(read_ablation_trials(args.ablation)) if args.ablation else None
    try:
        agents = load_agents(
            [Path(b) for b in args.bags], args.train, not args.quiet, args.namespace
        )
    except BagError as exc:
        # main reports ValueErrors as one-line errors; a BagError already names the file
        raise ValueError(str(exc)) from exc
    out = Path(args.out)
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
    )
    print_summary(results, out)
    return 0


def print_summary(results: dict[str, Any], out: Path) -> None:
    """The headline numbers and where everything went."""
    from tmaze_analysis.report import fmt

    meta = results["meta"]
    counts = ", ".join(f"{a} ({n})" for a, n in meta["trials_per_agent"].items())
    pooled = results["spatial_decoding"]["pooled"]
    print(f"agents (trials): {counts}")
    print(
        f"spatial decoding: {fmt(pooled['percent_exact'], 1)} % exact, mean error "
        f"{fmt(pooled['mean_error_bins'], 2)} bins (paper 58 %, 3.1 bins)"
    )
    for seg, r in results["trajectory_coding"].items():
        print(
            f"{seg:7s} {r['kind']:13s} {fmt(r['correct_percent'], 1):>5s} % correct, "
            f"{fmt(r['bins_off'], 2)} bins off, {r['n_laps']} test laps"
        )
    from tmaze_analysis.memory import memory_verdict

    for agent, m in results["memory"].items():
        b = results["behaviour"][agent]
        print(f"{agent}: fitness {fmt(b['fitness_mean'], 2)}; {memory_verdict(m)}")
    for name in ("perfect_memory", "memoryless_uniform", "memoryless_agent"):
        if base := results.get("baselines", {}).get(name):
            print(
                f"baseline {name}: fitness {fmt(base['fitness_mean'], 2)}, "
                f"steps {fmt(base['steps_mean'], 0)} ({base['n_trials']} oracle trials)"
            )
    print(f"results.json, report.html, report.md and {len(results['figures'])} figures in {out}")
