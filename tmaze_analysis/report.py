"""The analysis pipeline and its report: every result beside the paper's (docs/design.md §13).

`analyze` runs every analysis on {agent: trials}, draws the figures and writes `results.json`
and the report (markdown, and HTML with the figures embedded). In `results.json` every value is
plain JSON: NaN and +-inf, which mean "undefined" here (no data for a bin, a t statistic of
zero-variance correctness, a band from a single run), are written as null.

Verdicts: for a metric where more is better (fitness, % exact, route correctness) or less is
better (steps, errors, bins off), "similar" when within the metric's tolerance of the paper,
else "better" or "worse". Ablations are compared by effect size, the change from no ablation:
"similar", "no effect", "larger effect", "smaller effect" or "opposite direction"; significance by
"agrees"/"differs". Qualitative findings (prospective above chance, retrospective not, one
route order per agent, working memory of visited arms: fewer revisits than a memoryless chooser
with the agent's arm frequencies, one-sided permutation p < 0.05) get "agrees"/"differs". Each
agent's fitness is also set against the oracle's behavioural baselines (`baselines`).

Decoding verdicts set the evolved network against its controls (its inputs, an unevolved
network: `controls`) and baselines (majority, chance) by permutation tests, e.g. "RNN 54.5 % vs
inputs 77.5 %: no place code beyond the sensors"; a decoding number is compared with the paper's
only when the setting is the paper's (at least 20 trials of 5000 steps per agent, the first 15
training), and a route row with fewer than 5 test laps on one of its routes says "too few laps".
"""

from __future__ import annotations

import base64
import html
import json
import math
import os
import re
from collections import Counter
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from tmaze_analysis.ablation_stats import (
    LABELS,
    ablation_caption,
    ablation_cells,
    ablation_table,
    write_ablation_csv,
    write_ablation_json,
    write_ablation_markdown,
)
from tmaze_analysis.baselines import agent_behaviour, baselines, fitness_comparison
from tmaze_analysis.controls import (
    ROUTE_CONTROL_SOURCES,
    SensedTrial,
    control_description,
    control_sources,
    oracle_path_decoding,
)
from tmaze_analysis.curves import evolution_curves
from tmaze_analysis.decoding import (
    Trial,
    reference_matrix,
    spatial_decoding_by_agent,
    trial_matrices,
)
from tmaze_analysis.figures import (
    plot_ablation_bars,
    plot_activity_heatmaps,
    plot_bin_error_map,
    plot_evolution_curves,
    plot_trajectory,
    plot_transition_diagrams,
)
from tmaze_analysis.intervals import holm
from tmaze_analysis.memory import (
    ALPHA,
    excluded_memory,
    markov_null_statistic,
    memory_statistic,
    memory_verdict,
    paired_verdict,
)
from tmaze_analysis.order import order_effects
from tmaze_analysis.paper import DECODING_SETTING as PAPER_DECODING_SETTING
from tmaze_analysis.paper import PAPER
from tmaze_analysis.trajectory import SEGMENT_ROUTES, SIGNIFICANCE, trajectory_coding
from tmaze_evolver.checkpoint import atomic_write_bytes
from tmaze_evolver.provenance import provenance as provenance_of
from tmaze_sim.batch import DEFAULT_TASK
from tmaze_sim.maze import DEFAULT_MAZE
from tmaze_sim.task_config import TaskConfig

N_TRAIN = 15


@dataclass(frozen=True)
class Metric:
    """How a number is compared with the paper's: which way is better, what counts as similar."""

    label: str
    higher_is_better: bool
    tolerance: float
    decimals: int


METRICS: dict[str, Metric] = {
    "final_fitness": Metric("best-so-far fitness, last generation", True, 0.1, 2),
    "final_steps": Metric("steps of best-so-far, last generation (paper: below)", False, 150, 0),
    "percent_exact": Metric("% bins exactly right", True, 5.0, 1),
    "mean_error_bins": Metric("mean error (bins)", False, 0.3, 2),
    "mean_error_m": Metric("mean error (m)", False, 0.03, 3),
    "correct_percent": Metric("route correctness (%)", True, 5.0, 1),
    "bins_off": Metric("bins off", False, 0.2, 2),
    "fitness": Metric("fitness", True, 0.1, 2),
    "steps": Metric("steps", False, 100, 0),
}


# --- JSON ----------------------------------------------------------------------------------
def jsonable(obj: Any) -> Any:
    """Plain JSON data: numpy to Python, tuples to lists, paths to str, NaN and inf to None."""
    if isinstance(obj, Mapping):
        return {str(k): jsonable(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple | np.ndarray):
        return [jsonable(v) for v in obj]
    if isinstance(obj, np.generic):
        return jsonable(obj.item())
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    if isinstance(obj, Path):
        return str(obj)
    if obj is None or isinstance(obj, bool | int | str):
        return obj
    raise TypeError(f"not JSON-serialisable: {type(obj).__name__}")


# --- verdicts ------------------------------------------------------------------------------
def verdict(
    ours: float | None, paper: float, metric: Metric, ci: Sequence[float | None] | None = None
) -> str:
    """'similar' when the paper's value lies in our 95 % interval (or, without one, within the
    metric's tolerance), else 'better' or 'worse' in the metric's direction."""
    if ours is None or not math.isfinite(ours):
        return "n/a"
    low, high = ci if ci else (None, None)
    if low is not None and high is not None and math.isfinite(low) and math.isfinite(high):
        if low <= paper <= high:
            return "similar"
    elif abs(ours - paper) <= metric.tolerance:
        return "similar"
    return "better" if (ours > paper) == metric.higher_is_better else "worse"


def effect_verdict(ours: float | None, paper: float, tolerance: float) -> str:
    """Compare two effect sizes (change from no ablation)."""
    if ours is None or not math.isfinite(ours):
        return "n/a"
    if abs(ours - paper) <= tolerance:
        return "similar"
    if abs(ours) <= tolerance:  # no effect of our own to point either way
        return "no effect"
    if np.sign(ours) != np.sign(paper):
        return "opposite direction"
    return "larger effect" if abs(ours) > abs(paper) else "smaller effect"


def agreement(ours: Any, paper: Any) -> str:
    """'agrees' or 'differs' for qualitative findings."""
    return "agrees" if ours == paper else "differs"


def fmt(value: float | None, decimals: int) -> str:
    """A number for the report; undefined values as 'n/a'."""
    return "n/a" if value is None or not math.isfinite(value) else f"{value:.{decimals}f}"


Row = list[str]


def metric_row(
    section: str,
    key: str,
    ours: float | None,
    paper: float,
    ci: Sequence[float | None] | None = None,
) -> Row:
    """Section, metric, ours (with its 95 % CI where there is one), paper, verdict."""
    m = METRICS[key]
    return [
        section,
        m.label,
        fmt(ours, m.decimals) + (f" {interval(ci, m.decimals)}" if ci else ""),
        fmt(paper, m.decimals),
        verdict(ours, paper, m, ci),
    ]


def budget_text(budgets: Sequence[Mapping[str, int] | None]) -> str:
    """'30 generations x 30 genomes x 3 trials x 5000 steps' of the first run with a config."""
    b = next((b for b in budgets if b), None)
    if b is None:
        return "an unrecorded budget"
    return (
        f"{b['generations']} generations x {b['population']} genomes x {b['trials']} trials x "
        f"{b['max_steps']} steps"
    )


def evolution_rows(evo: Mapping[str, Any]) -> list[Row]:
    """Last-generation best-so-far and steps against the paper's plateau, and the validated
    agents' fitness against the paper's demo fitness; compared only with the paper's budget."""
    paper = PAPER["evolution"]
    rows = [metric_row("evolution", k, evo[k], paper[k]) for k in ("final_fitness", "final_steps")]
    rows.append(
        [
            "evolution",
            "chosen agents' fitness on fresh seeds (paper: demo, no ablation)",
            fmt(evo.get("agent_validation_fitness"), 2),
            fmt(PAPER["ablation"]["none"]["fitness"][0], 2),
            verdict(
                evo.get("agent_validation_fitness"),
                PAPER["ablation"]["none"]["fitness"][0],
                METRICS["fitness"],
            ),
        ]
    )
    if not evo.get("paper_budget"):
        budget = budget_text(evo.get("budgets") or [])
        reason = f"not comparable: {budget}, paper 200 x 50 x 5 x 5000"
        for row in rows:
            row[-1] = reason
    return rows


def decoding_setting(
    trials_by_agent: Mapping[str, Sequence[Trial]], n_train: int
) -> dict[str, Any]:
    """Our decoding setting beside the paper's: fewest trials of an agent, training trials and
    the recorded step limit (the demo's `max_steps` metadata, None unless all trials agree)."""
    limits = {
        (getattr(t, "metadata", None) or {}).get("max_steps")
        for trials in trials_by_agent.values()
        for t in trials
    }
    trials_per_agent = min(len(t) for t in trials_by_agent.values())
    max_steps = limits.pop() if len(limits) == 1 else None
    paper = PAPER_DECODING_SETTING
    comparable = (
        trials_per_agent >= paper["trials_per_agent"]
        and n_train == paper["n_train"]
        and max_steps == paper["max_steps"]
    )
    return {
        "trials_per_agent": trials_per_agent,
        "n_train": n_train,
        "max_steps": max_steps,
        "comparable": comparable,
    }


def not_comparable(setting: Mapping[str, Any]) -> str | None:
    """Why a decoding number cannot be set against the paper's; None when it can."""
    if setting.get("comparable"):
        return None
    steps = setting.get("max_steps") or "unrecorded"
    paper = PAPER_DECODING_SETTING
    return (
        f"not comparable: {setting['trials_per_agent']} trials of {steps} steps, "
        f"{setting['n_train']} training (paper {paper['trials_per_agent']} of "
        f"{paper['max_steps']}, {paper['n_train']})"
    )


def beyond(control: Mapping[str, Any]) -> bool:
    """Whether the paired permutation test finds the evolved network better than a control
    (Holm-adjusted across the family of comparisons where it was)."""
    p = control.get("p_rnn_beyond_holm", control.get("p_rnn_beyond"))
    return p is not None and p < SIGNIFICANCE


def spatial_verdict(pooled: Mapping[str, Any], controls: Mapping[str, Any]) -> str:
    """The evolved network's % exact against its controls' and the majority baseline's."""
    inputs, unevolved = controls["inputs"], controls["unevolved"]
    clock = controls.get("lap_clock")
    head = (
        f"RNN {fmt(pooled['percent_exact'], 1)} % vs inputs {fmt(inputs['percent_exact'], 1)} %, "
        f"unevolved {fmt(unevolved['percent_exact'], 1)} %"
        + (f", lap clock {fmt(clock['percent_exact'], 1)} %" if clock else "")
    )
    if not beyond(controls["majority"]):
        tail = "no place code beyond always guessing the most frequent bin"
    elif not beyond(inputs):
        tail = "no place code beyond the sensors"
    elif clock and not beyond(clock):
        tail = "no place code beyond a clock of the lap (its route and time, no sensing)"
    elif not beyond(unevolved):
        tail = "place code beyond the sensors, but no more than an unevolved network's"
    else:
        tail = "place code beyond the sensors and beyond an unevolved network"
    return f"{head}: {tail}"


def laps_text(per_route: Mapping[str, int]) -> str:
    """'route 1: 5, route 2: 4' test laps."""
    return ", ".join(f"route {r}: {n}" for r, n in per_route.items())


def too_few_laps(seg: Mapping[str, Any]) -> str | None:
    """'too few laps (route 1: 5, route 2: 4)' for a segment without enough test laps."""
    return None if seg["enough_laps"] else f"too few laps ({laps_text(seg['n_laps_per_route'])})"


def route_verdict(seg: Mapping[str, Any]) -> str:
    """A segment's route code: too few laps, none (label permutation), or how it compares with
    the controls (paired permutation)."""
    if few := too_few_laps(seg):
        return few
    head = f"RNN {fmt(seg['balanced_accuracy'], 1)} % (p {fmt(seg['p_permutation'], 4)})"
    if seg.get("p_permutation_holm", seg["p_permutation"]) >= SIGNIFICANCE:
        return f"{head}: no route code (Holm-adjusted p {fmt(seg.get('p_permutation_holm'), 4)})"
    controls = seg.get("controls")
    if not controls:
        return f"{head}: route code (no controls)"
    inputs, unevolved = controls["inputs"], controls["unevolved"]
    head += (
        f" vs inputs {fmt(inputs['balanced_accuracy'], 1)} %, "
        f"unevolved {fmt(unevolved['balanced_accuracy'], 1)} %"
    )
    if not beyond(inputs):
        return f"{head}: route code, but none beyond the sensors"
    if not beyond(unevolved):
        return f"{head}: route code beyond the sensors, but no more than an unevolved network's"
    return f"{head}: route code beyond the sensors and beyond an unevolved network"


def spatial_rows(spatial: Mapping[str, Any], setting: Mapping[str, Any]) -> list[Row]:
    """Pooled spatial decoding against the paper's (when comparable) and against the controls."""
    pooled = spatial["pooled"]
    rows = [
        metric_row("spatial decoding", k, pooled[k], v, pooled.get(f"{k}_ci95"))
        for k, v in PAPER["spatial_decoding"].items()
    ]
    if reason := not_comparable(setting):
        for row in rows:
            row[-1] = reason
    if controls := spatial.get("controls"):
        ours = (
            f"inputs {fmt(controls['inputs']['percent_exact'], 1)}, unevolved "
            f"{fmt(controls['unevolved']['percent_exact'], 1)}, majority bin "
            f"{fmt(controls['majority']['percent_exact'], 1)}, chance "
            f"{fmt(controls['chance']['percent_exact'], 1)}"
        )
        verdict_text = spatial_verdict(pooled, controls)
        rows.append(["spatial decoding", "controls: % exact", ours, "—", verdict_text])
    return rows


def trajectory_rows(traj: Mapping[str, Any], setting: Mapping[str, Any]) -> list[Row]:
    """Per segment: correctness and bins off against the paper's (enough laps, comparable
    setting), whether routes are coded (label permutation) and the controls."""
    rows = []
    reason = not_comparable(setting)
    for seg, paper in PAPER["trajectory_coding"].items():
        ours = traj[seg]
        section = f"trajectory {seg} ({ours['kind']})"
        few = too_few_laps(ours)
        metrics = [
            metric_row(section, k, ours[k], paper[k], ours.get(f"{k}_ci95"))
            for k in ("correct_percent", "bins_off")
        ]
        for row in metrics:
            row[-1] = few or reason or row[-1]
        coded = (
            "too few laps"
            if ours["coded"] is None
            else f"{'yes' if ours['coded'] else 'no'} (p {fmt(ours['p_permutation'], 4)})"
        )
        paper_coded = paper["above_chance"]
        rows += [
            *metrics,
            [
                section,
                f"route coded (label permutation, p < {SIGNIFICANCE}; paper: t-test)",
                coded,
                "yes" if paper_coded else "no",
                few or agreement(ours["coded"], paper_coded),
            ],
            [
                section,
                "balanced accuracy: RNN vs controls",
                ", ".join(
                    f"{name} {fmt(c['balanced_accuracy'], 1)}"
                    for name, c in {"RNN": ours, **ours.get("controls", {})}.items()
                )
                + f"; majority route {fmt(ours['majority_percent'], 1)} % correct",
                "—",
                route_verdict(ours),
            ],
        ]
    return rows


def ablation_rows(table: Mapping[str, Any]) -> list[Row]:
    """Baseline performance, then each ablation's effect size and significance."""
    cells = {(r["condition"], r["metric"]): r for r in table["rows"]}
    paper = PAPER["ablation"]
    rows = []
    for metric in ("fitness", "steps"):
        if ("none", metric) in cells:
            rows.append(
                metric_row(
                    "ablation: none",
                    metric,
                    cells["none", metric]["mean"],
                    paper["none"][metric][0],
                )
            )
    for cond, p in paper.items():
        if cond == "none":
            continue
        for metric in ("fitness", "steps"):
            ours = cells.get((cond, metric))
            if ours is None:
                continue
            m = METRICS[metric]
            paper_delta = p[metric][0] - paper["none"][metric][0]
            section = f"ablation: {LABELS[cond]}"
            rows.append(
                [
                    section,
                    f"{metric} change from none",
                    fmt(ours["delta"], m.decimals),
                    fmt(paper_delta, m.decimals),
                    effect_verdict(ours["delta"], paper_delta, m.tolerance),
                ]
            )
            paper_sig = metric in p["significant"]
            rows.append(
                [
                    section,
                    f"{metric} significant",
                    "yes" if ours["significant"] else "no",
                    "yes" if paper_sig else "no",
                    agreement(ours["significant"], paper_sig),
                ]
            )
    for cond in sorted({c for c, _ in cells} - set(paper)):  # this project's controls
        for metric in ("fitness", "steps"):
            ours = cells.get((cond, metric))
            if ours is None:
                continue
            significant = "significant" if ours["significant"] else "not significant"
            rows.append(
                [
                    f"ablation: {LABELS.get(cond, cond)}",
                    f"{metric} change from none",
                    fmt(ours["delta"], METRICS[metric].decimals),
                    "not run",
                    f"ours only ({significant})",
                ]
            )
    return rows


def order_rows(order: Mapping[str, Any]) -> list[Row]:
    """Idiosyncratic orders and the orders of perfect trials."""
    n_agents = len(order["agents"])
    distinct = order["n_distinct_orders"]
    perfect = Counter(tuple(s) for a in order["agents"].values() for s in a["perfect_orders"])
    top = ", ".join(map(str, perfect.most_common(1)[0][0])) if perfect else ""
    paper = PAPER["order_effects"]
    return [
        [
            "order effects",
            "agents with their own most common route order",
            f"{distinct} of {n_agents}",
            "each agent",
            agreement(distinct == n_agents, paper["one_order_per_agent"]),
        ],
        [
            "order effects",
            "perfect trials (fitness 5): count, most common order",
            f"{perfect.total()}; {top}" if perfect else "none",
            ", ".join(map(str, paper["perfect_trial_order"])),
            "—",
        ],
    ]


def comparison_rows(results: Mapping[str, Any]) -> list[Row]:
    """Every compared number of the results, section by section."""
    rows = []
    if "evolution" in results:
        rows += evolution_rows(results["evolution"])
    if "ablation" in results:
        ablation = ablation_rows(results["ablation"])
        evo = results.get("evolution")
        if evo is not None and not evo.get("paper_budget"):
            # an ablation's effect depends on how far evolution got: agents of a smaller budget
            # are not the paper's agents
            reason = f"not comparable: agents of {budget_text(evo.get('budgets') or [])}"
            for row in ablation:
                if row[3] != "not run":
                    row[-1] = reason
        rows += ablation
    if "memory" in results:
        rows += memory_rows(results["memory"])
    setting = results.get("meta", {}).get("decoding_setting", {})
    rows += spatial_rows(results["spatial_decoding"], setting)
    rows += trajectory_rows(results["trajectory_coding"], setting)
    rows += order_rows(results["order_effects"])
    return rows


# --- document ------------------------------------------------------------------------------
@dataclass(frozen=True)
class Heading:
    """A section title."""

    text: str
    level: int = 2


@dataclass(frozen=True)
class Paragraph:
    """A paragraph of text."""

    text: str  # may use **bold**


@dataclass(frozen=True)
class Table:
    """A table of text cells."""

    header: Row
    rows: list[Row]


@dataclass(frozen=True)
class FigureBlock:
    """A figure (PNG) with its caption."""

    path: Path
    caption: str


Block = Heading | Paragraph | Table | FigureBlock

CAPTIONS = {
    "bin_error_map": "Mean spatial-decoding error per bin over the test trials (grey: untested).",
    "activity_heatmaps": "Mean activity of each neuron per bin, training trials of the top agent.",
    "transitions": "Reward-arm transition probabilities per agent (arrows above 0.33).",
    "trajectory": "The best trial's path coloured by time; stars mark reward visits in order.",
    "evolution": "Best-so-far fitness and its steps per generation: mean over runs, 70 % t band.",
    "ablation": "Ablations: mean ± 95 % CI; diamonds are the paper's means; * significant.",
}
VERDICT_STYLE = {
    "better": "good",
    "agrees": "good",
    "similar": "neutral",
    "worse": "bad",
    "differs": "bad",
    "opposite direction": "bad",
    "larger effect": "neutral",
    "smaller effect": "neutral",
    "no effect": "neutral",
}


SPATIAL_COLUMNS = (  # header, key, decimals; a key with a `key`_ci95 shows its interval
    ("% exact per trial and bin [95 % CI]", "percent_exact", 1),
    ("% exact per bin, trials averaged [95 % CI]", "percent_exact_bin_average", 1),
    ("mean error (bins) [95 % CI]", "mean_error_bins", 2),
    ("mean error (m)", "mean_error_m", 3),
    ("chance % exact", "chance_percent_exact", 1),
    ("chance error (bins)", "chance_mean_error_bins", 2),
)


def spatial_row(name: str, summary: Mapping[str, Any]) -> Row:
    """One line of the spatial decoding table."""
    values = [
        fmt(summary.get(key), d)
        + (f" {interval(summary[f'{key}_ci95'], d)}" if f"{key}_ci95" in summary else "")
        for _, key, d in SPATIAL_COLUMNS
    ]
    return [name, *values, str(summary.get("n_predictions", "")), str(summary["n_test_trials"])]


CONTROL_NAMES = {  # results key -> row name
    "inputs": "control: the network's 91 inputs",
    "unevolved": "control: unevolved network",
    "lap_clock": "control: lap clock (route and time, no sensing)",
    "majority": "baseline: most frequent training bin",
}


def spatial_blocks(spatial: Mapping[str, Any], figures: Mapping[str, Path]) -> list[Block]:
    """Per-agent, pooled and control decoding table, the verdict, error map and heat maps."""
    pooled = spatial["pooled"]
    header = [
        "agent",
        *(h for h, _, _ in SPATIAL_COLUMNS),
        "predictions",
        "test trials",
        "p (RNN beyond)",
    ]
    rows = [[*spatial_row(a, s), ""] for a, s in spatial["agents"].items()]
    rows.append([*spatial_row("**pooled**", pooled), ""])
    controls = spatial.get("controls", {})
    for key, name in CONTROL_NAMES.items():
        if key in controls:
            c = controls[key]
            p = f"{fmt(c['p_rnn_beyond'], 4)} (Holm {fmt(c.get('p_rnn_beyond_holm'), 4)})"
            rows.append([*spatial_row(name, c), p])
    paper_decoding = {
        **PAPER["spatial_decoding"],
        "n_test_trials": PAPER_DECODING_SETTING["n_test_trials"],
    }
    rows.append([*spatial_row("paper", paper_decoding), ""])
    text = (
        "Each agent's test bins are decoded against the mean bin-activity matrix of its "
        f"first {pooled['n_train_trials_per_agent']} trials (nearest row, Euclidean). "
        "Chance: a uniform pick among the bins visited in training (the expectation of a "
        f"label-shuffled reference). {pooled['n_unreferenced']} test predictions fell on "
        "bins never visited in training."
    )
    if controls:
        text += (
            " Controls, decoded by the same rule from the same trials: the 91 inputs the "
            "network received (rebuilt from the recorded sensors), an unevolved network "
            "(a genome of the GA's initial population) run offline on those inputs, and a lap "
            "clock with no sensing at all (the route of the lap and the steps since it began), "
            "which decodes place as well as the paths repeat. p (RNN beyond): one-sided paired "
            "permutation test, test trials swapped between the evolved network and the "
            'control, Holm-adjusted across the controls. The paper\'s "58 % of the bins" '
            "is read both ways: over every test trial and bin, and per bin averaged over the "
            "test trials that visited it. Intervals: bootstrap 95 % CIs, test trials "
            f"resampled. **{spatial_verdict(pooled, controls)}.**"
        )
    paths: list[Block] = []
    if oracle := spatial.get("oracle_paths"):
        named = {
            "the network's 91 inputs": oracle["inputs"],
            "unevolved network, open loop": oracle["unevolved"],
            **{f"{a}'s network, open loop": s for a, s in oracle["agents"].items()},
        }
        paths = [
            Paragraph(
                "The same decoding on the oracle's centre-line paths (perfect memory, the "
                f"demo's {oracle['n_trials']} seeds and timeout, the same split), each network "
                "run open loop on the oracle's inputs: paths that repeat this well are decoded "
                "from the sensors alone, so a network shows a place code of its own only if it "
                "decodes beyond its inputs here too."
            ),
            Table(
                [
                    "source (oracle paths)",
                    *(h for h, _, _ in SPATIAL_COLUMNS),
                    "predictions",
                    "test trials",
                ],
                [spatial_row(name, summary) for name, summary in named.items()],
            ),
        ]
    return [
        Heading("Spatial decoding"),
        Paragraph(text),
        Table(header, rows),
        *paths,
        *figure_blocks(figures, ("bin_error_map", "activity_heatmaps")),
    ]


def trajectory_blocks(traj: Mapping[str, Any]) -> list[Block]:
    """A Table-2-like table: a column per segment."""
    segs = list(SEGMENT_ROUTES)
    paper = PAPER["trajectory_coding"]
    lines: list[tuple[str, Callable[[str], str]]] = [
        ("coding", lambda s: traj[s]["kind"]),
        ("test laps per route", lambda s: laps_text(traj[s]["n_laps_per_route"])),
        ("correctness (%)", lambda s: fmt(traj[s]["correct_percent"], 1)),
        ("paper correctness (%)", lambda s: fmt(paper[s]["correct_percent"], 0)),
        ("most frequent route (%)", lambda s: fmt(traj[s]["majority_percent"], 1)),
        ("balanced accuracy (%)", lambda s: fmt(traj[s]["balanced_accuracy"], 1)),
        ("chance (%)", lambda s: fmt(traj[s]["chance_percent"], 1)),
        ("p (label permutation)", lambda s: fmt(traj[s]["p_permutation"], 4)),
        ("bins off", lambda s: fmt(traj[s]["bins_off"], 2)),
        ("paper bins off", lambda s: fmt(paper[s]["bins_off"], 1)),
        ("paper's t-test vs chance: t", lambda s: fmt(traj[s]["t"], 2)),
        ("paper's t-test: p (one-sided)", lambda s: fmt(traj[s]["p"], 4)),
    ]

    def control(key: str, field: str, decimals: int) -> Callable[[str], str]:
        return lambda s: fmt(traj[s]["controls"][key][field], decimals)

    for key, name in (("inputs", "inputs"), ("unevolved", "unevolved network")):
        if all(key in traj[s].get("controls", {}) for s in segs):
            lines += [
                (f"{name}: balanced accuracy (%)", control(key, "balanced_accuracy", 1)),
                (f"{name}: p (label permutation)", control(key, "p_permutation", 4)),
                (f"RNN beyond {name}: p (paired)", control(key, "p_rnn_beyond", 4)),
            ]
    lines.append(("verdict", lambda s: route_verdict(traj[s])))
    return [
        Heading("Trajectory coding"),
        Paragraph(
            "Per segment, the route of each test lap is predicted from per-route references of "
            "the training laps (mean per-bin Euclidean distance over the bins both visited). "
            "Prospective: the route about to be taken; retrospective: the route just taken. "
            "Bins off: distance from each visited bin to the best-matching bin of the predicted "
            "route's reference. Balanced accuracy: the mean over routes of the share of each "
            "route's laps decoded right, which always answering the most frequent route cannot "
            "raise above chance. p (label permutation): the test laps' routes permuted within "
            "each agent (2000 permutations). The controls (the network's inputs, an unevolved "
            "network) are decoded by the same rule; p (paired): one-sided paired permutation "
            "test of the evolved network's balanced accuracy against the control's, test "
            "trials swapped. A segment with fewer than 5 test laps on a route gets no verdict."
        ),
        Table(["", *segs], [[name, *(get(s) for s in segs)] for name, get in lines]),
    ]


def order_blocks(order: Mapping[str, Any], figures: Mapping[str, Path]) -> list[Block]:
    """Per-agent orders and strong transitions, with the diagrams and a trajectory."""
    rows = []
    for agent, a in order["agents"].items():
        strong = ", ".join(f"{t['from']}→{t['to']} ({t['p']:.2f})" for t in a["strong_transitions"])
        rows.append(
            [
                agent,
                ", ".join(map(str, a["most_common_order"])) or "—",
                f"{a['most_common_order_trials']} of {a['n_trials']}",
                strong or "—",
                str(len(a["perfect_orders"])),
            ]
        )
    header = ["agent", "most common order", "trials", "transitions > 0.33", "perfect trials"]
    return [
        Heading("Order effects"),
        Table(header, rows),
        *figure_blocks(figures, ("transitions", "trajectory")),
    ]


def evolution_blocks(evo: Mapping[str, Any], figures: Mapping[str, Path]) -> list[Block]:
    """Final values, each run's validated agent, and the curves."""
    n = evo["n_runs"]
    band = "" if n >= 2 else " With one run there is no band over runs."
    agents = [a for a in evo.get("agents") or () if a is not None]
    chosen = "; ".join(
        f"generation {a['generation']}: training {fmt(a['training_fitness'], 2)}, "
        f"{a['validation_trials']} fresh seeds {fmt(a['validation_fitness_mean'], 2)} "
        f"± {fmt(a['validation_fitness_sd'], 2)} (sd)"
        for a in agents
    )
    return [
        Heading("Evolution"),
        Paragraph(
            f"{n} run(s) of {budget_text(evo.get('budgets') or [])}; last generation: best-so-far "
            f"fitness {fmt(evo['final_fitness'], 2)}, steps {fmt(evo['final_steps'], 0)} "
            "(paper, 200 generations: plateau close to 5, steps below 3500). Best-so-far is the "
            "maximum of many noisy few-trial means and overstates the agent; each run's agent is "
            "the best of its last generations' best genomes re-evaluated on fresh seeds"
            + (f" ({chosen})." if chosen else ".")
            + band
        ),
        *figure_blocks(figures, ("evolution",)),
    ]


def ablation_blocks(table: Mapping[str, Any], figures: Mapping[str, Path]) -> list[Block]:
    """The paper-style ablation table and the bar chart."""
    return [
        Heading("Ablation"),
        Table(*ablation_cells(table)),
        Paragraph(ablation_caption(table)),
        *figure_blocks(figures, ("ablation",)),
    ]


def memory_rows(memory: Mapping[str, Any]) -> list[Row]:
    """Per agent: does its network carry memory of the visited arms (the paper's claim of
    working memory)? Decided by the paired test against its state-reset twin where it ran
    (Holm-adjusted across agents), else by the independent-arms statistic, labelled so."""
    rows = []
    for agent, m in memory.items():
        if "paired" in m and m["paired"]["n_pairs"]:
            shows = m["p_paired_holm"] < ALPHA
            low, high = m["paired"]["revisit_difference_ci95"]
            ours = (
                f"{'yes' if shows else 'no'} (reset twin revisits "
                f"{fmt(m['paired']['revisit_difference_mean'], 2)} more, 95 % CI {fmt(low, 2)} "
                f"to {fmt(high, 2)}; Holm p = {fmt(m['p_paired_holm'], 3)})"
            )
            label = f"fewer revisits than its state-reset twin, paired (Holm p < {ALPHA})"
        elif m["n_laps"]:
            shows = m["p_permutation"] < ALPHA
            ours = f"{'yes' if shows else 'no'} ({memory_verdict(m).split(':')[0]})"
            label = (
                f"fewer revisits than memoryless with its arm frequencies (p < {ALPHA}; "
                "no reset twin: body and doors not controlled)"
            )
        else:
            rows.append([f"memory: {agent}", "revisits", "n/a (no lap after a first reward)",
                         "yes (working memory)", "n/a"])  # fmt: skip
            continue
        rows.append(
            [f"memory: {agent}", label, ours, "yes (working memory)", agreement(shows, True)]
        )
    return rows


BEHAVIOUR_HEADER = [
    "",
    "fitness: mean ± sd [95 % CI]",
    "steps: mean ± sd",
    "rewards",
    "repeats",
    "all four",
    "reflex active",
    "revisit prob. [95 % CI]",
    "independent-arms null",
    "p (perm.)",
    "previous-arm null",
    "p (Markov)",
    "laps",
    "trials",
]


def percent(fraction: float | None) -> str:
    """A fraction as '12.3 %'; undefined as 'n/a'."""
    return "n/a" if fraction is None or not math.isfinite(fraction) else f"{100 * fraction:.1f} %"


def interval(ci: Sequence[float | None] | None, decimals: int) -> str:
    """A 95 % interval as '[low, high]'."""
    low, high = ci if ci else (None, None)
    return f"[{fmt(low, decimals)}, {fmt(high, decimals)}]"


def exact(summary: Mapping[str, Any]) -> str:
    """A decoding summary's % exact with its interval, where it has one."""
    ci = summary.get("percent_exact_ci95")
    return fmt(summary["percent_exact"], 1) + (f" {interval(ci, 1)}" if ci else "")


def with_interval(values: Mapping[str, Any], name: str, decimals: int) -> str:
    """`name`_mean and its `name`_ci95 as 'mean [low, high]'."""
    return (
        f"{fmt(values[f'{name}_mean'], decimals)} {interval(values.get(f'{name}_ci95'), decimals)}"
    )


def behaviour_row(name: str, s: Mapping[str, Any], m: Mapping[str, Any]) -> Row:
    """One line of the behaviour table: a summary and its memory statistics."""
    markov = m.get("markov") or s.get("markov") or {}
    return [
        name,
        f"{fmt(s['fitness_mean'], 2)} ± {fmt(s['fitness_sd'], 2)} "
        + interval(s.get("fitness_ci95"), 2),
        f"{fmt(s['steps_mean'], 0)} ± {fmt(s['steps_sd'], 0)}",
        fmt(s["rewards_mean"], 2),
        fmt(s["repeats_mean"], 2),
        f"{s['n_all_rewards']} of {s['n_trials']}",
        percent(s.get("reflex_active_fraction_mean")),
        f"{fmt(m['observed'], 2)} {interval(m.get('observed_ci95'), 2)}",
        fmt(m["null_mean"], 2),
        fmt(m["p_permutation"], 3),
        fmt(markov.get("null_mean"), 2),
        fmt(markov.get("p_markov"), 3),
        str(m["n_laps"]),
        str(s["n_trials"]),
    ]


PAIRED_HEADER = [
    "agent",
    "fitness: agent / reset twin",
    "fitness difference [95 % CI]",
    "p (fitness)",
    "revisits per lap: agent / reset twin",
    "revisit difference [95 % CI]",
    "p (paired)",
    "Holm p",
    "pairs",
    "trials for 80 % power",
    "the network carries memory",
]


def paired_rows(results: Mapping[str, Any]) -> list[Row]:
    """One row per agent with a state-reset twin: the paired memory test."""
    rows = []
    base = results.get("baselines", {})
    for agent, m in results["memory"].items():
        if "paired" not in m:
            continue
        t = m["paired"]
        twin = base["state_reset"][agent]
        rerun = base["agent_rerun"][agent]
        n80 = t["power"]["n_for_80_percent"]
        rows.append(
            [
                agent,
                f"{fmt(rerun['fitness_mean'], 2)} / {fmt(twin['fitness_mean'], 2)}",
                with_interval(t, "fitness_difference", 2),
                fmt(t["p_paired_fitness"], 3),
                f"{fmt(t['revisit_rate_agent'], 2)} / {fmt(t['revisit_rate_twin'], 2)}",
                with_interval(t, "revisit_difference", 2),
                fmt(t["p_paired"], 3),
                fmt(m["p_paired_holm"], 3),
                str(t["n_pairs"]),
                "more than tried" if n80 is None else str(n80),
                "yes" if m["p_paired_holm"] < ALPHA else "no",
            ]
        )
    return rows


def behaviour_blocks(results: Mapping[str, Any]) -> list[Block]:
    """Each agent's fitness, steps and memory beside the baselines and reactive controls, the
    paired memory test, and verdicts."""
    behaviour, memory = results["behaviour"], results["memory"]
    base = results.get("baselines")
    rows = [behaviour_row(f"**{a}**", behaviour[a], memory[a]) for a in memory]
    text = [
        Paragraph(
            "Fitness: mean ± sd over trials, then the bootstrap 95 % confidence interval of the "
            "mean (trials resampled); the paper's ± figures are 95 % CIs. Revisit probability: "
            "the share of reward entries after each trial's first whose arm was entered before "
            "in the trial, with its 95 % CI. Independent-arms null: what a chooser drawing every "
            "lap's arm from the agent's own arm frequencies would revisit on the same laps; p: "
            "one-sided, the agent's laps permuted across trials "
            f"({next(iter(memory.values()))['n_permutations']} permutations). Previous-arm "
            "null: the same chooser conditioned on the arm of the lap before (a robot whose body "
            "alternates sides is not memory); p from its martingale z. Neither null controls "
            "for what the body and the doors carry from lap to lap: the paired test below does."
        )
    ]
    paired: list[Block] = []
    if base:
        own = base["memoryless_agent"]["agents"]
        named = {f"memoryless (oracle), {a}'s arm frequencies": own[a] for a in own}
        named["memoryless uniform (oracle)"] = base["memoryless_uniform"]
        named["perfect memory (oracle)"] = base["perfect_memory"]
        named[f"blind drive ({base['blind_drive']['speed']:g} rad/s, no network)"] = base[
            "blind_drive"
        ]
        for a, s in base.get("state_reset", {}).items():
            named[f"{a}, state reset at every lap"] = s
        for a, s in base.get("memoryless_own_pace", {}).items():
            named[f"memoryless at {a}'s own pace"] = s
        rows += [behaviour_row(name, s, s["memory"]) for name, s in named.items()]
        perfect = base["perfect_memory"]
        text.append(
            Paragraph(
                "Baselines: the oracle navigator (true pose, corridor centre lines) driven by "
                f"the arm choices named, on the demo's {len(base['seeds'])} trial seeds with its "
                f"{base['max_steps']}-step timeout; they show what the choice of arms alone is "
                "worth at the oracle's speed. Reactive controls: the blind robot (no network, "
                "both wheels at the best constant speed of a small grid, chosen on other seeds, "
                "through the reflex); each agent with its network state zeroed whenever it leaves "
                "home; memoryless arm choices at the agent's own lap times."
                + (
                    ""
                    if perfect["n_all_rewards"] == perfect["n_trials"]
                    else f" At this timeout even perfect memory collects all four rewards in only "
                    f"{perfect['n_all_rewards']} of {perfect['n_trials']} trials: fitness and "
                    "steps cannot show memory here."
                )
            )
        )
        if rows_paired := paired_rows(results):
            paired = [
                Heading("Does the network carry memory? The paired test"),
                Paragraph(
                    "Each agent against itself with its network state zeroed at every lap start, "
                    "trial for trial on the same seeds: whatever the body, the reflex and the "
                    "doors carry from lap to lap, both keep; only the network's memory is gone. "
                    "Differences: the twin's revisits per lap less the agent's, the agent's "
                    "fitness less the twin's, with bootstrap 95 % CIs over pairs; p: one-sided "
                    "sign-flip permutation; Holm: adjusted across agents. Power: the least "
                    "number of trials (of 5, 10, 20, 40) at which this test detects perfect "
                    "memory against memoryless choices at the agent's own pace 80 % of the time."
                ),
                Table(PAIRED_HEADER, rows_paired),
            ]
    for agent, m in memory.items():
        mine = behaviour[agent]
        line = f"**{agent}**: fitness {with_interval(mine, 'fitness', 2)} (95 % CI)"
        if base:
            own = base["memoryless_agent"]["agents"][agent]
            line += (
                f", {fitness_comparison(mine, own)} memoryless with its own arm "
                f"frequencies ({fmt(own['fitness_mean'], 2)}), "
                f"{fitness_comparison(mine, base['memoryless_uniform'])} memoryless "
                f"uniform ({fmt(base['memoryless_uniform']['fitness_mean'], 2)}), "
                f"{fitness_comparison(mine, base['blind_drive'])} the blind robot "
                f"({fmt(base['blind_drive']['fitness_mean'], 2)}), "
                f"{fitness_comparison(mine, base['perfect_memory'])} perfect memory "
                f"({fmt(base['perfect_memory']['fitness_mean'], 2)}) (Welch's t-tests, p < 0.05)"
            )
        verdict = (
            paired_verdict(m["paired"], m["p_paired_holm"])
            if "paired" in m
            else memory_verdict(m) + " (independent-arms null only)"
        )
        text.append(Paragraph(f"{line}. {verdict[0].upper()}{verdict[1:]}."))
    return [Heading("Behaviour and memory"), Table(BEHAVIOUR_HEADER, rows), *text, *paired]


def figure_blocks(figures: Mapping[str, Path], names: Sequence[str]) -> list[Block]:
    """The named figures that exist, with their captions."""
    return [FigureBlock(Path(figures[n]), CAPTIONS.get(n, n)) for n in names if n in figures]


def report_blocks(results: Mapping[str, Any], figures: Mapping[str, Path]) -> list[Block]:
    """The whole report as a list of blocks, rendered to markdown and to HTML alike."""
    meta = results.get("meta", {})
    counts = ", ".join(f"{a} ({n})" for a, n in meta.get("trials_per_agent", {}).items())
    blocks: list[Block] = [
        Heading("tmaze analysis report", 1),
        Paragraph(
            f"Agents (trials): {counts}; the first {meta.get('n_train', N_TRAIN)} trials of each "
            "agent build the references, the rest are tested. Paper: Zou et al. 2021."
        ),
        Heading("Comparison with the paper"),
        Paragraph(
            "Verdicts: **better/worse/similar** in the metric's direction (more fitness, % exact "
            "and correctness is better; fewer steps, smaller errors and bins off are better), "
            "similar within a tolerance per metric; ablations by effect size (change from no "
            "ablation) and "
            "by agreement of significance."
        ),
        Table(["section", "metric", "ours", "paper", "verdict"], comparison_rows(results)),
    ]
    if "evolution" in results:
        blocks += evolution_blocks(results["evolution"], figures)
    if "ablation" in results:
        blocks += ablation_blocks(results["ablation"], figures)
    if "memory" in results:
        blocks += behaviour_blocks(results)
    blocks += spatial_blocks(results["spatial_decoding"], figures)
    blocks += trajectory_blocks(results["trajectory_coding"])
    blocks += order_blocks(results["order_effects"], figures)
    return blocks


# --- rendering -----------------------------------------------------------------------------
def markdown(blocks: Sequence[Block], out_dir: Path) -> str:
    """Markdown; figures linked relative to the report's folder."""
    parts = []
    for b in blocks:
        if isinstance(b, Heading):
            parts.append(f"{'#' * b.level} {b.text}")
        elif isinstance(b, Paragraph):
            parts.append(b.text)
        elif isinstance(b, Table):
            lines = ["| " + " | ".join(b.header) + " |", "|" + "---|" * len(b.header)]
            lines += ["| " + " | ".join(r) + " |" for r in b.rows]
            parts.append("\n".join(lines))
        else:
            rel = Path(os.path.relpath(b.path, out_dir)).as_posix()
            caption = b.caption.replace("*", "\\*")
            parts.append(f"![{caption}]({rel})\n\n*{caption}*")
    return "\n\n".join(parts) + "\n"


def inline_html(text: str) -> str:
    """Escape text, keeping the markdown subset the report uses (**bold**, \\*)."""
    escaped = html.escape(text).replace("\\*", "&#42;")
    return re.sub(r"\*\*(.+?)\*\*", r"<strong>\1</strong>", escaped)


def html_cell(text: str, tag: str = "td") -> str:
    """A table cell, verdicts coloured by class."""
    style = VERDICT_STYLE.get(text)
    cls = f' class="{style}"' if style else ""
    return f"<{tag}{cls}>{inline_html(text)}</{tag}>"


def embedded_png(path: Path) -> str:
    """A data: URI of a PNG, so the HTML stands alone."""
    return "data:image/png;base64," + base64.b64encode(Path(path).read_bytes()).decode("ascii")


CSS = """
body { font-family: -apple-system, "Segoe UI", Roboto, Helvetica, Arial, sans-serif;
       max-width: 1150px; margin: 2em auto; padding: 0 1em; color: #222; line-height: 1.45; }
h1 { border-bottom: 2px solid #1f4fb4; padding-bottom: .2em; }
h2 { margin-top: 2em; color: #1f4fb4; }
table { border-collapse: collapse; margin: 1em 0; font-size: .92em; }
th, td { border: 1px solid #d0d0d0; padding: .3em .6em; text-align: left; }
th { background: #f0f3fa; }
tr:nth-child(even) td { background: #fafafa; }
td.good { color: #17702b; font-weight: 600; }
td.bad { color: #b01c1c; font-weight: 600; }
td.neutral { color: #555; }
figure { margin: 1.5em 0; }
figure img { max-width: 100%; border: 1px solid #e0e0e0; }
figcaption { font-size: .9em; color: #555; }
"""


def html_page(blocks: Sequence[Block]) -> str:
    """A self-contained HTML page (inline CSS, figures as base64 PNG)."""
    body = []
    for b in blocks:
        if isinstance(b, Heading):
            body.append(f"<h{b.level}>{inline_html(b.text)}</h{b.level}>")
        elif isinstance(b, Paragraph):
            body.append(f"<p>{inline_html(b.text)}</p>")
        elif isinstance(b, Table):
            head = "".join(html_cell(h, "th") for h in b.header)
            rows = "".join("<tr>" + "".join(html_cell(c) for c in r) + "</tr>" for r in b.rows)
            body.append(f"<table><thead><tr>{head}</tr></thead><tbody>{rows}</tbody></table>")
        else:
            alt = html.escape(b.caption, quote=True)
            body.append(
                f'<figure><img src="{embedded_png(b.path)}" alt="{alt}">'
                f"<figcaption>{inline_html(b.caption)}</figcaption></figure>"
            )
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>tmaze analysis report</title><style>{CSS}</style></head><body>\n"
        + "\n".join(body)
        + "\n</body></html>\n"
    )


def summary_rows(results: Mapping[str, Any]) -> list[Row]:
    """The headline of a study, one column per agent: fitness against the reactive controls,
    the paired memory test beside the other nulls, and place decoding against its controls,
    every figure with its 95 % interval (what docs/results/ shows: `results_page`)."""
    memory, behaviour = results["memory"], results["behaviour"]
    base = results.get("baselines", {})
    spatial = results["spatial_decoding"]
    agents = list(memory)

    def each(cell: Callable[[str], str]) -> list[str]:
        return [cell(a) for a in agents]

    def fit(s: Mapping[str, Any]) -> str:
        return with_interval(s, "fitness", 2)

    rows = [["fitness (demo, mean [95 % CI])", *each(lambda a: fit(behaviour[a]))]]
    if "state_reset" in base:
        rows += [
            ["its state-reset twin", *each(lambda a: fit(base["state_reset"][a]))],
            ["memoryless at its own pace", *each(lambda a: fit(base["memoryless_own_pace"][a]))],
        ]
    if "blind_drive" in base:
        blind = base["blind_drive"]
        blind_cell = f"{fit(blind)} at {blind['speed']:g} rad/s"
        rows.append(["blind robot (no network, its best speed)", *each(lambda a: blind_cell)])
        rows.append(["perfect memory (oracle)", *each(lambda a: fit(base["perfect_memory"]))])
        rows.append(
            ["memoryless uniform (oracle)", *each(lambda a: fit(base["memoryless_uniform"]))]
        )
    if all("paired" in memory[a] for a in agents):
        rows += [
            [
                "revisits per lap: agent / reset twin, difference [95 % CI]",
                *each(
                    lambda a: (
                        f"{fmt(memory[a]['paired']['revisit_rate_agent'], 2)} / "
                        f"{fmt(memory[a]['paired']['revisit_rate_twin'], 2)}, "
                        + with_interval(memory[a]["paired"], "revisit_difference", 2)
                    )
                ),
            ],
            [
                "paired test: p (Holm p)",
                *each(
                    lambda a: (
                        f"{fmt(memory[a]['p_paired'], 3)} ({fmt(memory[a]['p_paired_holm'], 3)})"
                    )
                ),
            ],
            [
                "the network carries memory",
                *each(
                    lambda a: (
                        "yes"
                        if memory[a]["p_paired_holm"] < ALPHA
                        else f"no: none saving over {excluded_memory(memory[a]['paired']):.2f} "
                        "revisits per lap"
                    )
                ),
            ],
        ]

    def p_holm(a: str, key: str) -> str:
        return f"{fmt(memory[a][key], 3)} ({fmt(memory[a].get(f'{key}_holm'), 3)})"

    rows.append(["independent-arms null: p (Holm p)", *each(lambda a: p_holm(a, "p_permutation"))])
    rows.append(["previous-arm null: p", *each(lambda a: fmt(memory[a]["markov"]["p_markov"], 3))])
    place = spatial["agents"]
    rows.append(["place decoding, % exact [95 % CI]", *each(lambda a: exact(place[a]))])
    for key, name in (("inputs", "its inputs"), ("lap_clock", "the lap clock")):
        if key in spatial.get("controls", {}):
            control: Mapping[str, Any] = spatial["controls"][key]["agents"]
            rows.append([f"place decoding from {name}", *[exact(control[a]) for a in agents]])
    if oracle := spatial.get("oracle_paths"):
        inputs = exact(oracle["inputs"])
        rows.append(
            [
                "on the oracle's paths: its network open loop / the inputs",
                *each(lambda a: f"{exact(oracle['agents'][a])} / {inputs}"),
            ]
        )
    return [["", *agents], *rows]


def build_report(
    results: Mapping[str, Any], figures: Mapping[str, Path], out_dir: Path
) -> tuple[Path, Path]:
    """Write report.md, report.html and summary.md (`summary_rows`) into out_dir; returns the
    report's two paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    blocks = report_blocks(results, figures)
    md, page = out_dir / "report.md", out_dir / "report.html"
    # each written whole or not at all: a signal or a full disk leaves the earlier file
    atomic_write_bytes(md, markdown(blocks, out_dir).encode())
    atomic_write_bytes(page, html_page(blocks).encode())
    header, *rows = summary_rows(results)
    atomic_write_bytes(out_dir / "summary.md", markdown([Table(header, rows)], out_dir).encode())
    return md, page


# --- pipeline ------------------------------------------------------------------------------
def mean_fitness(trials: Sequence[Trial]) -> float:
    """Mean fitness over an agent's complete trials (-inf if none)."""
    values = [t.fitness for t in trials if t.fitness is not None]
    return float(np.mean(values)) if values else -math.inf


def best_trial(trials_by_agent: Mapping[str, Sequence[Trial]]) -> tuple[str, Trial]:
    """The agent and trial of the highest fitness, fewest steps breaking ties."""
    candidates = [(a, t) for a, trials in trials_by_agent.items() for t in trials]
    return max(
        candidates,
        key=lambda at: (-math.inf if at[1].fitness is None else at[1].fitness, -len(at[1].bin)),
    )


def paper_ablation_means() -> dict[str, dict[str, float]]:
    """The paper's ablation means, {condition: {metric: mean}}."""
    return {c: {m: v[m][0] for m in ("fitness", "steps")} for c, v in PAPER["ablation"].items()}


def analyze(
    trials_by_agent: Mapping[str, Sequence[SensedTrial]],
    out_dir: Path,
    run_dirs: Sequence[Path] | None = None,
    ablation: Mapping[str, Mapping[str, Any]] | None = None,
    n_train: int = N_TRAIN,
    baseline_seeds: Sequence[int] | np.ndarray | None = None,
    baseline_steps: int | None = None,
    genomes: Mapping[str, np.ndarray] | None = None,
    provenance: Mapping[str, Any] | None = None,
    task: TaskConfig = DEFAULT_TASK,
) -> dict[str, Any]:
    """Run every analysis, write figures, results.json and the report; return the results.

    `ablation`: {condition: {"fitness": values, "steps": values}}. With `baseline_seeds` and
    `baseline_steps` (the demo's trial seeds and timeout) the baselines run too: the oracle's,
    the blind robot, and with `genomes` ({agent: genome}) each agent's reactive controls and the
    paired memory test against its state-reset twin (`memory.paired_memory_test`, Holm-adjusted
    across agents). `provenance` (seeds and per-trial outcomes of the stages before) is written
    beside the code, libraries and machine. Returns the JSON-ready results exactly as written
    to results.json.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    fig_dir = out_dir / "figures"
    n_bins = len(DEFAULT_MAZE.bin_centers)
    sources = control_sources(trials_by_agent)
    results: dict[str, Any] = {
        "meta": {
            "agents": list(trials_by_agent),
            "trials_per_agent": {a: len(t) for a, t in trials_by_agent.items()},
            "n_train": n_train,
            "null_means": "undefined: not a number or infinite (e.g. no data)",
            "decoding_setting": decoding_setting(trials_by_agent, n_train),
            "controls": control_description(),
            "task": task.to_dict(),
        },
        "spatial_decoding": spatial_decoding_by_agent(trials_by_agent, n_train, controls=sources),
        "trajectory_coding": trajectory_coding(
            trials_by_agent,
            n_train,
            controls={k: v for k, v in sources.items() if k in ROUTE_CONTROL_SOURCES},
        ),
        "order_effects": order_effects(trials_by_agent),
        "behaviour": {a: agent_behaviour(t) for a, t in trials_by_agent.items()},
        "memory": {
            a: memory_statistic([trial.reward_sequence for trial in t])
            for a, t in trials_by_agent.items()
        },
    }
    for a, t in trials_by_agent.items():
        results["memory"][a]["markov"] = markov_null_statistic([x.reward_sequence for x in t])
    adjust(results["memory"], "p_permutation")
    if baseline_seeds is not None and baseline_steps is not None:
        base = baselines(
            trials_by_agent, baseline_seeds, baseline_steps, genomes=genomes, task=task
        )
        results["baselines"] = base
        for a, test in base.get("paired", {}).items():
            results["memory"][a].update(paired=test, p_paired=test["p_paired"])
        adjust(results["memory"], "p_paired")
        if genomes and len(baseline_seeds) > n_train:
            results["spatial_decoding"]["oracle_paths"] = oracle_path_decoding(
                genomes, baseline_seeds, baseline_steps, n_train, task
            )
    results["provenance"] = {
        **provenance_of(),
        **(provenance or {}),
        "demo_trials": {
            a: [
                {
                    "seed": x.seed,
                    "fitness": x.fitness,
                    "steps": len(x.pose),
                    "reward_sequence": list(x.reward_sequence),
                }
                for x in t
            ]
            for a, t in trials_by_agent.items()
        },
    }
    top = max(trials_by_agent, key=lambda a: mean_fitness(trials_by_agent[a]))
    reference = reference_matrix(trial_matrices(trials_by_agent[top][:n_train], n_bins))
    agent, trial = best_trial(trials_by_agent)
    figures = {
        "bin_error_map": plot_bin_error_map(
            results["spatial_decoding"]["pooled"]["per_bin_mean_error"],
            fig_dir / "bin_error_map.png",
        ),
        "activity_heatmaps": plot_activity_heatmaps(reference, fig_dir / "activity_heatmaps.png"),
        "transitions": plot_transition_diagrams(
            {a: np.asarray(v["matrix"]) for a, v in results["order_effects"]["agents"].items()},
            fig_dir / "transitions.png",
        ),
        "trajectory": plot_trajectory(trial, fig_dir / "trajectory.png"),
    }
    results["meta"].update(heatmap_agent=top, trajectory_agent=agent, trajectory_seed=trial.seed)
    if run_dirs:
        results["evolution"] = evolution_curves(run_dirs)
        figures["evolution"] = plot_evolution_curves(
            results["evolution"],
            fig_dir / "evolution.png",
            references={
                "fitness": PAPER["evolution"]["final_fitness"],
                "steps": PAPER["evolution"]["final_steps"],
            },
        )
    if ablation:
        table = ablation_table(ablation)
        results["ablation"] = table
        write_ablation_csv(table, out_dir / "ablation.csv")
        write_ablation_json(table, out_dir / "ablation.json")
        write_ablation_markdown(table, out_dir / "ablation.md")
        figures["ablation"] = plot_ablation_bars(
            table, fig_dir / "ablation.png", paper_ablation_means()
        )
    results["figures"] = {
        k: Path(os.path.relpath(p, out_dir)).as_posix() for k, p in figures.items()
    }
    clean = jsonable(results)
    atomic_write_bytes(
        out_dir / "results.json", json.dumps(clean, indent=2, allow_nan=False).encode()
    )
    build_report(clean, figures, out_dir)
    return clean


def adjust(per_agent: Mapping[str, dict[str, Any]], key: str) -> None:
    """Holm-adjust `key`'s p-values across agents, written beside it as `key`_holm."""
    agents = [a for a, m in per_agent.items() if key in m]
    for a, p in zip(agents, holm([per_agent[a][key] for a in agents]), strict=True):
        per_agent[a][f"{key}_holm"] = p


def print_summary(results: dict[str, Any], out: Path) -> None:
    """The headline numbers and where everything went."""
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
    for agent, m in results["memory"].items():
        b = results["behaviour"][agent]
        says = (
            paired_verdict(m["paired"], m["p_paired_holm"]) if "paired" in m else memory_verdict(m)
        )
        print(f"{agent}: fitness {fmt(b['fitness_mean'], 2)}; {says}")
    for name in ("perfect_memory", "memoryless_uniform", "memoryless_agent", "blind_drive"):
        if base := results.get("baselines", {}).get(name):
            print(
                f"baseline {name}: fitness {fmt(base['fitness_mean'], 2)} "
                f"{interval(base.get('fitness_ci95'), 2)} (95 % CI), "
                f"steps {fmt(base['steps_mean'], 0)} ({base['n_trials']} trials)"
            )
    print(f"results.json, report.html, report.md and {len(results['figures'])} figures in {out}")
