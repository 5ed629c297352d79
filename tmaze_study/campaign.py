"""The evolving-memory campaign's table, figures and page, from its bundled runs.

    python -m tmaze_study.campaign [REPOSITORY]    # scores every row, writes the page

Each row is a bundled run directory (`ROWS`: the campaign's under config/agents/campaign/, the
paper GA's memory-task runs as the baseline). Its agent and the agent's state-reset twin play
the same 60 seeds, none of them a trial or validation seed of any row's run (checked), and the
paired test of docs/design.md §10.6 compares them; p is Holm-adjusted over the campaign. Beside
it: what the run cost (trial evaluations, wall time), the agent's fitness with its bootstrap
interval, the smallest memory the test excludes, arm visits per trial, and the agent network's
dynamics (spectral radius, largest Lyapunov exponent, saturated share) on the first seed.

Written: docs/campaign/results.json (every number, per-seed fitness included, which a
test re-scores from the bundled runs), curves.png (best and mean fitness per generation),
forest.png (each agent beside its twin) and docs/evolving-memory.md, whose verdict is made
from the numbers, not written by hand.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from tmaze_evolver.checkpoint import json_bytes
from tmaze_evolver.config import migrate_config
from tmaze_sim.task_config import TASK_PRESETS, task_config_from_dict

CAMPAIGN = Path("config") / "agents" / "campaign"
BASELINE = Path("config") / "agents" / "memory"
RESULTS = Path("docs") / "campaign"
PAGE = Path("docs") / "evolving-memory.md"
# Seeds no run of the campaign met (checked in `unseen_seeds`): the demo seeds of 6, 7 and 8
# (`tmaze reproduce --seed`), 60 pairs, where 20 leave partial memory unseen (docs/design.md §7.2).
SEEDS = tuple(range(6000, 6020)) + tuple(range(7000, 7020)) + tuple(range(8000, 8020))
ALPHA = 0.01  # the campaign's threshold on Holm p (the target)


def rows(repo: Path) -> list[tuple[str, Path]]:
    """(row name, run directory): the campaign's, by name, then the baseline's runs."""
    campaign = sorted((d.name, d / "run_0") for d in (repo / CAMPAIGN).iterdir() if d.is_dir())
    baseline = [(f"baseline-{d.name}", d) for d in sorted((repo / BASELINE).glob("run_*"))]
    return [*campaign, *baseline]


def run_seeds(run_dir: Path) -> set[int]:
    """Every trial seed a run evolved or validated on."""
    from tmaze_evolver.evaluation import trial_seeds_for_generation

    config = migrate_config(json.loads((run_dir / "config.json").read_text()))
    seeds = {
        int(s)
        for g in range(config["generations"])
        for s in trial_seeds_for_generation(config["run_seed"], g, config["trials"])
    }
    return seeds | {int(s) for s in json.loads((run_dir / "validation.json").read_text())["seeds"]}


def unseen_seeds(run_dirs: Sequence[Path]) -> np.ndarray:
    """SEEDS, after checking that no run met one of them (a ValueError names the run)."""
    for run_dir in run_dirs:
        met = sorted(run_seeds(run_dir) & set(SEEDS))
        if met:
            raise ValueError(f"{run_dir} evolved or validated on seeds {met} of the test")
    return np.array(SEEDS, np.int64)


def describe_options(config: Mapping[str, Any]) -> str:
    """The row's search in words: its settings beside the paper's, its start."""
    from tmaze_evolver.ga import GAConfig

    if config["strategy"] == "ga":
        paper = GAConfig().to_dict()
        changed = {k: v for k, v in config["ga"].items() if paper.get(k) != v and k != "population"}
    else:
        changed = dict(config["strategy_settings"])
    start = config.get("init_from")
    origin = "random start" if start is None else f"from {Path(start).parent.parent.name}/"
    origin += "" if start is None else Path(start).parent.name
    settings = ", ".join(f"{k} {v:g}" for k, v in changed.items()) or "paper's settings"
    if config["reevaluate_top"]:
        settings += (
            f", its {config['reevaluate_top']} best {config['reevaluate_trials']} trials more"
        )
    return f"{settings}; {origin}"


def task_name(config: Mapping[str, Any]) -> str:
    task = task_config_from_dict(config.get("task"))
    return next((name for name, t in TASK_PRESETS.items() if t == task), "custom")


def score_rows(repo: Path) -> dict[str, Any]:
    """Every row scored (see the module doc) as results.json holds it."""
    from tmaze_analysis.curves import read_generations
    from tmaze_analysis.intervals import bootstrap_ci, holm
    from tmaze_analysis.memory import excluded_memory, paired_memory_test
    from tmaze_analysis.reactive import agent_twins
    from tmaze_controller.dynamics import (
        lyapunov_exponent,
        saturated_share,
        spectral_radius,
        trial_record,
    )
    from tmaze_controller.genome import load_genome
    from tmaze_evolver.fast import FastEvaluator
    from tmaze_evolver.run import agent_genome_file

    named = rows(repo)
    seeds = unseen_seeds([d for _, d in named])
    out: list[dict[str, Any]] = []
    starts: dict[str, float] = {}  # a start genome's fitness on the seeds, by its file
    for name, run_dir in named:
        config = migrate_config(json.loads((run_dir / "config.json").read_text()))
        task = task_config_from_dict(config["task"])
        genome = load_genome(agent_genome_file(run_dir))
        twins = agent_twins({name: genome}, seeds, config["max_steps"], task=task)[name]
        intact, reset = twins["intact"].outcomes, twins["state_reset"].outcomes
        test = paired_memory_test(
            [o.reward_sequence for o in intact],
            [o.reward_sequence for o in reset],
            [o.fitness for o in intact],
            [o.fitness for o in reset],
        )
        fitness = [o.fitness for o in intact]
        twin_fitness = [o.fitness for o in reset]
        inputs, activity = trial_record(genome, int(seeds[0]), config["max_steps"], task)
        curve = read_generations(run_dir)
        start = config.get("init_from")
        if start is not None and start not in starts:
            scored = FastEvaluator(task=task).evaluate(
                load_genome(repo / start)[None], seeds, config["max_steps"]
            )
            starts[start] = float(scored.genome_fitness[0])
        validation = json.loads((run_dir / "validation.json").read_text())
        per_generation = config["ga"]["population"] * config["trials"]
        per_generation += config["reevaluate_top"] * config["reevaluate_trials"]
        out.append(
            {
                "row": name,
                "run_dir": str(run_dir.relative_to(repo)),
                "strategy": config["strategy"],
                "options": describe_options(config),
                "task": task_name(config),
                "generations": config["generations"],
                "trial_evaluations": config["generations"] * per_generation,
                "trials_per_generation": per_generation,
                "validation_trials": len(validation["candidates"]) * config["validation_trials"],
                "wall_time_s": float(curve["elapsed_s"][-1]),
                "fitness": fitness,
                "fitness_mean": float(np.mean(fitness)),
                "fitness_ci95": bootstrap_ci(fitness),
                "start_fitness_mean": None if start is None else starts[start],
                "twin_fitness_mean": float(np.mean(twin_fitness)),
                "twin_fitness_ci95": bootstrap_ci(twin_fitness),
                "arm_visits_per_trial": float(np.mean([len(o.reward_sequence) for o in intact])),
                "paired": test,
                "excluded_memory": excluded_memory(test),
                "rho": spectral_radius(genome),
                "lyapunov": lyapunov_exponent(genome, inputs),
                "saturated": saturated_share(activity),
                "best": curve["best"].tolist(),
                "mean": curve["mean"].tolist(),
            }
        )
    for row, p in zip(out, holm([r["paired"]["p_paired"] for r in out]), strict=True):
        row["p_holm"] = p
    return {"seeds": seeds.tolist(), "alpha": ALPHA, "rows": out}


def verdict(results: Mapping[str, Any]) -> str:
    """The campaign's answer in plain words, from its numbers."""
    carriers = [r for r in results["rows"] if r["p_holm"] < results["alpha"]]
    n = len(results["seeds"])
    if not carriers:
        smallest = min(r["excluded_memory"] for r in results["rows"])
        return (
            f"No agent of the campaign carries memory: no row's paired test reaches Holm p < "
            f"{results['alpha']:g} on {n} unseen seeds; the tightest row excludes memory saving "
            f"more than {smallest:.2f} revisits per lap."
        )
    names = ", ".join(r["row"] for r in carriers)
    seeded = [r for r in carriers if "from trained" in r["options"]]
    text = (
        f"{len(carriers)} of {len(results['rows'])} agents carry memory by the paired test "
        f"(Holm p < {results['alpha']:g} on {n} unseen seeds): {names}."
    )
    if len(seeded) == len(carriers):
        subject = "It was" if len(carriers) == 1 else "Each was"
        text += (
            f" {subject} evolved from the hand-wired network (config/agents/trained-memory): "
            "evolution kept a memory it was given; no run from an evolved agent or a random "
            "start found one."
        )
    others = [r for r in results["rows"] if r not in carriers]
    if others:
        text += (
            f" The other rows exclude memory saving more than "
            f"{min(r['excluded_memory'] for r in others):.2f} to "
            f"{max(r['excluded_memory'] for r in others):.2f} revisits per lap."
        )
    return text


def markdown_table(results: Mapping[str, Any]) -> str:
    head = (
        "| row | strategy | options | task | budget (trials) | wall time | agent fitness [95 % CI] "
        "| its start | reset twin | paired p (Holm) | memory excluded above | arm visits / trial "
        "| rho(W_rr) | Lyapunov / step |"
    )
    lines = [head, "| " + " | ".join(["---"] * (head.count("|") - 1)) + " |"]
    for r in results["rows"]:
        low, high = r["fitness_ci95"]
        p = r["paired"]["p_paired"]
        lines.append(
            f"| {r['row']} | {r['strategy']} | {r['options']} | {r['task']} "
            f"| {r['trial_evaluations']:,} | {r['wall_time_s'] / 60:.0f} min "
            f"| {r['fitness_mean']:.2f} [{low:.2f}, {high:.2f}] | {_start(r)} "
            f"| {r['twin_fitness_mean']:.2f} "
            f"| {p:.4f} ({r['p_holm']:.4f}) | {r['excluded_memory']:.2f} "
            f"| {r['arm_visits_per_trial']:.1f} | {r['rho']:.2f} | {r['lyapunov']:+.3f} |"
        )
    return "\n".join(lines)


def _start(row: Mapping[str, Any]) -> str:
    start = row["start_fitness_mean"]
    return "random" if start is None else f"{start:.2f}"


def plot_curves(results: Mapping[str, Any], path: Path) -> Path:
    from matplotlib.figure import Figure

    from tmaze_analysis.figures import save

    fig = Figure(figsize=(11, 4))
    for k, key in enumerate(("best", "mean"), start=1):
        ax = fig.add_subplot(1, 2, k)
        for r in results["rows"]:
            spent = np.arange(1, len(r[key]) + 1) * r["trials_per_generation"]
            ax.plot(spent, r[key], lw=1.2, label=r["row"])
        ax.set_xscale("log")
        ax.set_xlabel("trial evaluations spent (log scale)")
        ax.set_ylabel(f"{key} genome fitness of the generation")
        ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    fig.suptitle("The campaign's runs by what they spent (a generation's leaders: all trials)")
    return save(fig, path)


def plot_forest(results: Mapping[str, Any], path: Path) -> Path:
    from tmaze_analysis.figures import plot_memory_forest

    forest = [
        (
            r["row"],
            {
                "agent": (r["fitness_mean"], *r["fitness_ci95"]),
                "state_reset": (r["twin_fitness_mean"], *r["twin_fitness_ci95"]),
            },
        )
        for r in results["rows"]
    ]
    return plot_memory_forest(forest, path, trials=len(results["seeds"]))


def page(results: Mapping[str, Any]) -> str:
    n = len(results["seeds"])
    return f"""# Evolving memory: the campaign

<!-- generated by `python -m tmaze_study.campaign` from {RESULTS}/results.json; do not edit -->

**Verdict.** {verdict(results)}

Each row is one bundled run (`run_dir` in results.json): its agent and the agent's state-reset
twin on the same {n} seeds that no run evolved or validated on (6000-6019, 7000-7019, 8000-8019).
The paired test is the one of docs/design.md §10.6, its p Holm-adjusted over the
{len(results["rows"])} rows. "Memory excluded above" is the upper end of the revisit
difference's 95 % interval: an agent saving more revisits per lap than that would have been
seen. "Its start" is what the genome the run began from scores on the same seeds. The dynamics
are the agent network's on seed {results["seeds"][0]}: the spectral radius of W_rr and the
largest finite-time Lyapunov exponent per control step (above 0 a difference in state grows).
Budgets count the generations' trial evaluations; choosing each agent took
{results["rows"][0]["validation_trials"]} more (docs/design.md §8).

{markdown_table(results)}

![each agent beside its state-reset twin](campaign/forest.png)

![best and mean fitness per generation](campaign/curves.png)

How the rows were chosen, what each costs and what they say: docs/design.md §7.2.
"""


def main(argv: Sequence[str] | None = None) -> int:
    repo = Path(argv[0]) if argv else Path.cwd()
    results = score_rows(repo)
    out = repo / RESULTS
    out.mkdir(parents=True, exist_ok=True)
    (out / "results.json").write_bytes(json_bytes(results))
    plot_curves(results, out / "curves.png")
    plot_forest(results, out / "forest.png")
    (repo / PAGE).write_text(page(results))
    print(verdict(results))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
