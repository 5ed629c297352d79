"""Ablation statistics (docs/design.md §10.7, paper Table 1): mean +- t-based 95 % CI per
condition and metric, Wilcoxon rank-sum test of each ablation against no ablation,
Bonferroni-corrected.

Input: {condition: {"fitness": values, "steps": values}}, one value per trial (the paper pooled
5 agents x 20 trials per condition). The threshold is alpha / (number of ablations compared with
the control): 0.01 / 6 for the paper's six, 0.01 / 8 with this project's two reflex controls.
"""

from __future__ import annotations

import csv
import io
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from scipy import stats

from tmaze_evolver.checkpoint import atomic_write_bytes

CONTROL = "none"
ALPHA = 0.01
CI_LEVEL = 0.95
METRICS = ("fitness", "steps")
LABELS = {
    "none": "No Ablation",
    "proximity": "Proximity Sensors",
    "accelerometer": "Linear accelerometer",
    "vision": "Grayscale Vision",
    "input_weights": "Input Weights",
    "recurrent_weights": "Recurrent Weights",
    "output_weights": "Output Weights",
    "proximity_reflex": "Proximity, reflex too (ours)",
    "reflex_off": "Reflex off (ours)",
}
METRIC_LABELS = {"fitness": "Fitness", "steps": "Elapsed Steps"}
DECIMALS = {"fitness": 2, "steps": 0}  # as the paper prints them
CSV_FIELDS = ("condition", "metric", "n", "mean", "ci", "delta", "statistic", "p", "significant")


def t_interval_halfwidth(values: ArrayLike, level: float) -> float:
    """Half width of the t-based confidence interval of the mean (NaN below two values)."""
    v = np.asarray(values, float)
    if v.size < 2:
        return float("nan")
    return float(stats.t.ppf((1 + level) / 2, v.size - 1) * stats.sem(v))


def bonferroni_threshold(alpha: float, n_comparisons: int) -> float:
    """Per-test significance threshold for `n_comparisons` tests at family-wise `alpha`."""
    return alpha / n_comparisons


def ablation_row(
    condition: str, metric: str, values: ArrayLike, control: ArrayLike, threshold: float | None
) -> dict[str, Any]:
    """One table cell: mean, CI, difference from the control and, for ablations, the test.

    JSON-ready by construction: an undefined CI (one trial) is None, not NaN.
    """
    v = np.asarray(values, float)
    c = np.asarray(control, float)
    if v.size == 0 or c.size == 0:
        raise ValueError(f"no {metric} values for {condition!r} or the control")
    ci = t_interval_halfwidth(v, CI_LEVEL)
    row = {
        "condition": condition,
        "metric": metric,
        "n": int(v.size),
        "mean": float(v.mean()),
        "ci": None if np.isnan(ci) else ci,
        "delta": float(v.mean() - c.mean()),
        "statistic": None,
        "p": None,
        "significant": False,
    }
    if threshold is not None:
        res = stats.ranksums(v, c)
        row.update(statistic=float(res.statistic), p=float(res.pvalue))
        row["significant"] = bool(res.pvalue < threshold)
    return row


def ablation_table(
    data: Mapping[str, Mapping[str, ArrayLike]], control: str = CONTROL, alpha: float = ALPHA
) -> dict[str, Any]:
    """The ablation table: a row per condition and metric, control first."""
    if control not in data:
        raise KeyError(f"no control condition {control!r} among {sorted(data)}")
    ablations = [c for c in data if c != control]
    threshold = bonferroni_threshold(alpha, max(len(ablations), 1))
    rows = [
        ablation_row(
            cond, m, data[cond][m], data[control][m], None if cond == control else threshold
        )
        for cond in [control, *ablations]
        for m in METRICS
    ]
    return {
        "control": control,
        "alpha": alpha,
        "n_comparisons": len(ablations),
        "threshold": threshold,
        "ci_level": CI_LEVEL,
        "rows": rows,
    }


def table_cell(row: Mapping[str, Any]) -> str:
    """'mean ± ci' in the paper's precision, bold with an asterisk when significant."""
    d = DECIMALS[row["metric"]]
    ci = "n/a" if row["ci"] is None else f"{row['ci']:.{d}f}"
    text = f"{row['mean']:.{d}f} ± {ci}"
    return f"**{text}\\***" if row["significant"] else text


def write_ablation_csv(table: Mapping[str, Any], path: Path) -> Path:
    """One line per condition and metric."""
    path = Path(path)
    text = io.StringIO(newline="")
    writer = csv.DictWriter(text, fieldnames=CSV_FIELDS)
    writer.writeheader()
    writer.writerows(table["rows"])
    atomic_write_bytes(path, text.getvalue().encode())
    return path


def write_ablation_json(table: Mapping[str, Any], path: Path) -> Path:
    """The table as JSON."""
    path = Path(path)
    atomic_write_bytes(path, json.dumps(table, indent=2, allow_nan=False).encode())
    return path


def ablation_cells(table: Mapping[str, Any]) -> tuple[list[str], list[list[str]]]:
    """Header and rows of the paper-style table: a row per condition, a column per metric."""
    cells: dict[str, dict[str, str]] = {}
    for row in table["rows"]:
        cells.setdefault(row["condition"], {})[row["metric"]] = table_cell(row)
    header = ["", *(METRIC_LABELS[m] for m in METRICS)]
    rows = [[LABELS.get(c, c), *(by_metric[m] for m in METRICS)] for c, by_metric in cells.items()]
    return header, rows


def ablation_caption(table: Mapping[str, Any]) -> str:
    """What the table's numbers and marks mean."""
    control = LABELS.get(table["control"], table["control"])
    return (
        f"Mean ± {table['ci_level']:.0%} CI (t-based); bold with * = Wilcoxon rank-sum against "
        f"{control}, p < {table['alpha']}/{table['n_comparisons']} = {table['threshold']:.4f} "
        "(Bonferroni)."
    )


def ablation_markdown(table: Mapping[str, Any]) -> str:
    """The table laid out like the paper's Table 1, with its caption."""
    header, rows = ablation_cells(table)
    lines = ["| " + " | ".join(header) + " |", "|---" * len(header) + "|"]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join([*lines, "", ablation_caption(table)]) + "\n"


def write_ablation_markdown(table: Mapping[str, Any], path: Path) -> Path:
    """The paper-style table as a markdown file."""
    path = Path(path)
    atomic_write_bytes(path, ablation_markdown(table).encode())
    return path
