"""Agents' trials from bags, as `tmaze analyze` and the study's report read them (docs/design.md
§10): each path is one agent, a bag (rosbag2 directory or .mcap file) or a directory of bags,
whose episodes are that agent's trials in name order. The agent is named after the `agent`
recorded in the bags' metadata by `tmaze demo` when all its bags agree and the names of all
paths differ, else after the path's directory name.
"""

from __future__ import annotations

import json
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from tmaze_evolver.checkpoint import atomic_write_bytes
from tmaze_sim.errors import UserError
from tmaze_sim.task_config import TaskConfig, task_config_from_dict

if TYPE_CHECKING:
    from tmaze_analysis.records import TrialArrays


def bag_paths(path: Path) -> list[Path]:
    """The bags an argument names: itself if it is a bag (a .mcap file, or a directory with
    metadata.yaml or .mcap files), else its subdirectories that are bags, in name order
    (tmaze_analysis.bag.reader.bags_in: stray .mcap files beside them are not read)."""
    from tmaze_analysis.bag.reader import bags_in

    return bags_in(path)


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
    paths: Sequence[Path],
    n_train: int,
    progress: bool = True,
    namespace: str = "",
    few_ok: bool = False,
) -> dict[str, list[TrialArrays]]:
    """{agent: trials} of each argument's bags (see the module docstring; their topics under
    `namespace`), checked; with `few_ok`, an agent may have no more trials than `n_train` (for
    `trial_figures`), but not none."""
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
    found = [agent_name(p, trials) for p, trials in loaded]
    named = [n for n in found if n is not None]
    if len(named) < len(found) or len(set(named)) < len(named):
        named = [p.resolve().name for p, _ in loaded]
    if len(set(named)) < len(named):
        raise UserError(f"agents need distinct directory names, got {named}")
    agents = {}
    for name, (path, trials) in zip(named, loaded, strict=True):
        if not trials:
            raise UserError(f"{path}: no trials (no episode in its bags)")
        if len(trials) <= n_train and not few_ok:
            raise UserError(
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


def too_few(agents: Mapping[str, Sequence[TrialArrays]], n_train: int) -> list[str]:
    """The agents with no trial to test once `n_train` have built the references."""
    return [name for name, trials in agents.items() if len(trials) <= n_train]


def trial_summary(trial: TrialArrays) -> dict[str, Any]:
    """What one trial did, as results.json lists it."""
    return {
        "source": trial.source,
        "seed": trial.seed,
        "steps": trial.n_steps,
        "complete": trial.complete,
        "fitness": trial.fitness,
        "rewards": trial.rewards,
        "repeats": trial.repeats,
        "routes_completed": trial.routes_completed,
        "reward_sequence": list(trial.reward_sequence),
    }


def trial_figures(
    agents: Mapping[str, Sequence[TrialArrays]], out_dir: Path, why: str
) -> dict[str, Any]:
    """The per-trial part of the analysis, for agents with too few trials for the rest (one
    recorded trial of a real robot): each trial's path with its reward visits, and its neurons'
    mean activity on the maze's bins, as figures; each trial's outcome in results.json, with
    ``why`` the decoding analyses were left out. Returns what results.json holds."""
    from tmaze_analysis.decoding import reference_matrix, trial_matrices
    from tmaze_analysis.figures import plot_activity_heatmaps, plot_trajectory
    from tmaze_sim.maze import DEFAULT_MAZE

    out_dir.mkdir(parents=True, exist_ok=True)
    fig_dir = out_dir / "figures"
    n_bins = len(DEFAULT_MAZE.bin_centers)
    results: dict[str, Any] = {
        "meta": {"agents": list(agents), "per_trial_only": why},
        "trials": {},
        "figures": {},
    }
    for name, trials in agents.items():
        results["trials"][name] = [trial_summary(t) for t in trials]
        for k, trial in enumerate(trials):
            stem = f"{name}_trial{k}"
            title = f"{name}, trial {k}" + ("" if trial.seed is None else f" (seed {trial.seed})")
            figures = {
                "trajectory": plot_trajectory(
                    trial, fig_dir / f"{stem}_trajectory.png", title=title
                ),
                "activity_heatmaps": plot_activity_heatmaps(
                    reference_matrix(trial_matrices([trial], n_bins)),
                    fig_dir / f"{stem}_activity_heatmaps.png",
                ),
            }
            results["figures"][stem] = {k: str(v.relative_to(out_dir)) for k, v in figures.items()}
    atomic_write_bytes(
        out_dir / "results.json", (json.dumps(results, indent=2, allow_nan=False) + "\n").encode()
    )
    return results


def recorded_genomes(trials_by_agent: Mapping[str, Sequence[Any]]) -> dict[str, np.ndarray]:
    """Each agent's genome where its bags name one (`tmaze demo` records the file and its
    SHA-256) that still exists with that hash; an agent without one is named on stderr (its
    reactive controls that need the network, the state-reset twin, are left out)."""
    from tmaze_controller.genome import file_sha256, load_genome

    out: dict[str, np.ndarray] = {}
    for agent, trials in trials_by_agent.items():
        named = {(t.metadata.get("genome"), t.metadata.get("genome_sha256")) for t in trials}
        path, sha = next(iter(named)) if len(named) == 1 else (None, None)
        found = bool(path and sha) and Path(str(path)).is_file()
        if found and file_sha256(str(path)) == sha:
            out[agent] = load_genome(str(path))
            continue
        print(
            f"tmaze analyze: {agent}: its bags name no genome file that is still there unchanged; "
            "no state-reset twin or paired memory test for it",
            file=sys.stderr,
        )
    return out


def recorded_task(trials_by_agent: Mapping[str, Sequence[Any]]) -> TaskConfig:
    """The task the bags were recorded in (`tmaze demo` writes it; bags from before: the
    default); a ValueError where they disagree."""
    tasks = {
        json.dumps(t.metadata.get("task"), sort_keys=True)
        for trials in trials_by_agent.values()
        for t in trials
    }
    if len(tasks) > 1:
        raise UserError("the bags were recorded in different tasks; analyse them apart")
    return task_config_from_dict(json.loads(tasks.pop()) if tasks else None)
