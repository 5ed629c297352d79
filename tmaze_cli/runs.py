"""Run directories named on the command line, checked before any work starts.

The report reads a run's generations.csv, config.json and validation.json only at its end (the
evolution curves); a malformed one found there would cost every stage before it and end as an
internal error. Reading them the way the report does, up front, refuses it in one line.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

from tmaze_sim.errors import UserError


def check_run_dirs(runs: Sequence[Path], option: str) -> None:
    """ValueError naming the first run directory whose files the evolution curves cannot read."""
    from tmaze_analysis.curves import evolution_curves
    from tmaze_study.construct import is_constructed

    for run in runs:
        if is_constructed(run):  # no evolution: nothing for the curves to read
            continue
        try:
            evolution_curves([run])
        except (OSError, ValueError, KeyError, IndexError, TypeError, AttributeError) as exc:
            raise UserError(
                f"{option} {run}: not a usable run directory (its generations.csv, config.json "
                f"or validation.json: {type(exc).__name__}: {exc})"
            ) from None
