"""The outcome of one trial (docs/design.md §5.1): the typed contract from the simulator on.

`TrialOutcome` is what `tmaze_sim.rollout.trial_outcomes` gives per trial and what flows on to
the evaluators (`tmaze_evolver.fast.result_from_outcomes`), the ROS back-end, the studies and
the CLI. Where an outcome leaves the process (the simulator node's ``episode_end`` event on
``task/events``, a bag, ``tmaze trial --json``, results files) it goes as `to_dict`: the keys of
`FIELDS` in that order, the optional ones left out when unknown; `from_dict` reads it back.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, fields
from typing import TYPE_CHECKING, Any

import numpy as np

from .events import TaskEvent

if TYPE_CHECKING:
    from .task import TaskState


@dataclass(frozen=True, slots=True, kw_only=True)
class TrialOutcome:
    """One trial's result. ``reward_sequence``: arms 1..4 in visiting order, repeats included.

    Optional fields, left out of `to_dict` when None:
    ``seed``: None where the trial's seed is unknown (an offline replay of a path without one).
    ``reflex_active_fraction``: the fraction of steps on which the avoidance reflex changed the
    command; known only where the policy ran in-process and counted them (the fast path), so
    None for outcomes that come over ``task/events`` (the ROS path).
    """

    seed: int | None
    fitness: float
    rewards: int
    repeats: int
    reward_visits: int
    routes_completed: int
    steps: int
    reward_sequence: list[int]
    reflex_active_fraction: float | None = None

    def to_dict(self) -> dict[str, Any]:
        """The wire and file form: `FIELDS` in order, None-valued optional fields left out."""
        out: dict[str, Any] = {}
        for name in FIELDS:
            value = getattr(self, name)
            if value is None and name in OPTIONAL_FIELDS:
                continue
            out[name] = list(value) if name == "reward_sequence" else value
        return out

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> TrialOutcome:
        """An outcome from its `to_dict` form (other keys, such as an event's, are ignored)."""
        seed, reflex = data.get("seed"), data.get("reflex_active_fraction")
        return cls(
            seed=None if seed is None else int(seed),
            fitness=float(data["fitness"]),
            rewards=int(data["rewards"]),
            repeats=int(data["repeats"]),
            reward_visits=int(data["reward_visits"]),
            routes_completed=int(data["routes_completed"]),
            steps=int(data["steps"]),
            reward_sequence=[int(a) for a in data["reward_sequence"]],
            reflex_active_fraction=None if reflex is None else float(reflex),
        )

    def end_event(self) -> TaskEvent:
        """The ``episode_end`` task event that announces this outcome."""
        return {"event": "episode_end", "step": self.steps, **self.to_dict()}


FIELDS: tuple[str, ...] = tuple(f.name for f in fields(TrialOutcome))
OPTIONAL_FIELDS = frozenset({"seed", "reflex_active_fraction"})


def task_outcomes(
    task: TaskState,
    seeds: Sequence[int | None],
    reflex_fraction: np.ndarray | None = None,
) -> list[TrialOutcome]:
    """The outcome of every trial of `task` (row i run with seeds[i]); with `reflex_fraction`
    (N,) their reflex_active_fraction."""
    fit = task.fitness
    return [
        TrialOutcome(
            seed=None if seed is None else int(seed),
            fitness=float(fit[i]),
            rewards=int(task.rewards[i]),
            repeats=int(task.repeats[i]),
            reward_visits=int(task.reward_visits[i]),
            routes_completed=int(task.routes_completed[i]),
            steps=int(task.steps[i]),
            reward_sequence=list(task.reward_sequence[i]),
            reflex_active_fraction=None if reflex_fraction is None else float(reflex_fraction[i]),
        )
        for i, seed in enumerate(seeds)
    ]
